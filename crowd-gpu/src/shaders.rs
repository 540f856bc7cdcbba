//! The WGSL sources, one file per stage in `shaders/`, each prefixed with the shared definitions of
//! `shaders/structs.wgsl` (the WGSL twins of the `#[repr(C)]` records), embedded at compile time.

/// The shared struct definitions and constants.
pub const STRUCTS: &str = include_str!("../../shaders/structs.wgsl");

/// One shader stage of the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Counter reset and GPU-written dispatch/draw arguments (`args.wgsl`).
    Args,
    /// Reduce-then-scan prefix sums (`scan.wgsl`).
    Scan,
    /// Frustum culling and stable compaction (`cull.wgsl`).
    Cull,
    /// LOD selection (`select.wgsl`).
    Select,
    /// Plan slots and buffer ranges (`allocate.wgsl`).
    Allocate,
    /// Index generation (`generate.wgsl`).
    Generate,
    /// Skinning (`skin.wgsl`).
    Skin,
    /// The draw (`draw.wgsl`).
    Draw,
}

impl Stage {
    /// Every stage.
    pub const ALL: [Stage; 8] = [
        Stage::Args,
        Stage::Scan,
        Stage::Cull,
        Stage::Select,
        Stage::Allocate,
        Stage::Generate,
        Stage::Skin,
        Stage::Draw,
    ];

    /// The stage's own file (without the shared prefix).
    pub fn body(self) -> &'static str {
        match self {
            Stage::Args => include_str!("../../shaders/args.wgsl"),
            Stage::Scan => include_str!("../../shaders/scan.wgsl"),
            Stage::Cull => include_str!("../../shaders/cull.wgsl"),
            Stage::Select => include_str!("../../shaders/select.wgsl"),
            Stage::Allocate => include_str!("../../shaders/allocate.wgsl"),
            Stage::Generate => include_str!("../../shaders/generate.wgsl"),
            Stage::Skin => include_str!("../../shaders/skin.wgsl"),
            Stage::Draw => include_str!("../../shaders/draw.wgsl"),
        }
    }

    /// The file name in `shaders/`.
    pub fn file(self) -> &'static str {
        match self {
            Stage::Args => "args.wgsl",
            Stage::Scan => "scan.wgsl",
            Stage::Cull => "cull.wgsl",
            Stage::Select => "select.wgsl",
            Stage::Allocate => "allocate.wgsl",
            Stage::Generate => "generate.wgsl",
            Stage::Skin => "skin.wgsl",
            Stage::Draw => "draw.wgsl",
        }
    }

    /// The complete source: shared definitions, then the stage.
    pub fn source(self) -> String {
        format!("{STRUCTS}\n// ---- {} ----\n{}", self.file(), self.body())
    }

    /// The compiled module (for [`Stage::Draw`] without the exact-barycentrics entry points; see
    /// [`draw_module`]).
    pub fn module(self, device: &wgpu::Device) -> wgpu::ShaderModule {
        device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(self.file()),
            source: wgpu::ShaderSource::Wgsl(self.source().into()),
        })
    }
}

/// The draw's extra fragment entry points that recompute the CPU's barycentrics (needs the
/// `primitive_index` WGSL extension).
pub const DRAW_EXACT: &str = include_str!("../../shaders/draw_exact.wgsl");

/// The draw's source: with `exact`, `enable primitive_index;` first and `draw_exact.wgsl` last.
pub fn draw_source(exact: bool) -> String {
    if exact {
        format!(
            "enable primitive_index;\n{}\n// ---- draw_exact.wgsl ----\n{DRAW_EXACT}",
            Stage::Draw.source()
        )
    } else {
        Stage::Draw.source()
    }
}

/// The draw's module (see [`draw_source`]).
pub fn draw_module(device: &wgpu::Device, exact: bool) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("draw.wgsl"),
        source: wgpu::ShaderSource::Wgsl(draw_source(exact).into()),
    })
}
