//! Every pipeline of the frame and the bind group layout of each shader file (one explicit layout per
//! file, shared by its entry points). No stage binds more than 8 storage buffers (skin.wgsl: 8).

use crate::bindings::{self, Slot};
use crate::shaders::Stage;
use crowd_core::frame::FrameVertex;

use Slot::{Read, ReadWrite, TextureArray, Uniform};

/// Bindings of args.wgsl: frame, state.
pub const ARGS: &[Slot] = &[Uniform, ReadWrite];
/// Bind group 1 of the kernels that write dispatch arguments: the args buffer.
pub const ARGS_GROUP: &[Slot] = &[ReadWrite];
/// Bindings of cull.wgsl: frame, instances, characters, clips, elements, state, candidates.
pub const CULL: &[Slot] = &[Uniform, Read, Read, Read, ReadWrite, ReadWrite, ReadWrite];
/// Bindings of select.wgsl: frame, candidates, chars, lod, elements, weights, state.
pub const SELECT: &[Slot] = &[Uniform, Read, Read, Read, ReadWrite, ReadWrite, ReadWrite];
/// Bindings of allocate.wgsl: frame, candidates, elements, plan, state.
pub const ALLOCATE: &[Slot] = &[Uniform, Read, Read, ReadWrite, ReadWrite];
/// Bindings of generate.wgsl: plan, instances, characters, triangles, collapse, state (group 1:
/// [`CHUNK`] with the index buffer).
pub const GENERATE: &[Slot] = &[Read, Read, Read, Read, Read, Read];
/// Group 1 of generate and skin: the chunk's parameters and its window of the frame buffer.
pub const CHUNK: &[Slot] = &[Uniform, ReadWrite];
/// Bindings of skin.wgsl: frame, plan, instances, characters, clips, vertices, joints (palettes or
/// the DQS table), state (group 1: [`CHUNK`] with the vertex buffer).
pub const SKIN: &[Slot] = &[Uniform, Read, Read, Read, Read, Read, Read, Read];
/// Bindings of draw.wgsl: frame, materials, plan, instances, textures, characters, sRGB thresholds,
/// and for draw_exact.wgsl the frame index and vertex buffers.
pub const DRAW: &[Slot] = &[
    Uniform,
    Read,
    Read,
    Read,
    TextureArray,
    Read,
    Uniform,
    Read,
    Read,
];

/// The colour, depth and id formats and sample count the draw pipeline renders with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetFormats {
    /// Colour target; an sRGB format gets linear output (the hardware encodes), any other the
    /// CPU's sRGB formula in the shader.
    pub color: wgpu::TextureFormat,
    /// Depth target (Depth32Float to match the CPU).
    pub depth: wgpu::TextureFormat,
    /// A second colour target receiving each pixel's plan slot (`R32Uint`), or none.
    pub id: Option<wgpu::TextureFormat>,
    /// MSAA samples (1 to match the CPU image).
    pub sample_count: u32,
    /// Use the exact-barycentrics fragment entry points (draw_exact.wgsl) where the device has
    /// `PRIMITIVE_INDEX`.
    pub exact: bool,
}

/// The layouts and pipelines.
pub struct Pipelines {
    /// The args group's layout (group 1 of the argument-writing kernels).
    pub args_group_layout: wgpu::BindGroupLayout,
    /// The chunk group's layout (group 1 of generate and skin).
    pub chunk_layout: wgpu::BindGroupLayout,
    /// args.wgsl layout.
    pub args_layout: wgpu::BindGroupLayout,
    /// cull.wgsl layout.
    pub cull_layout: wgpu::BindGroupLayout,
    /// select.wgsl layout.
    pub select_layout: wgpu::BindGroupLayout,
    /// allocate.wgsl layout.
    pub allocate_layout: wgpu::BindGroupLayout,
    /// generate.wgsl layout.
    pub generate_layout: wgpu::BindGroupLayout,
    /// skin.wgsl layout.
    pub skin_layout: wgpu::BindGroupLayout,
    /// draw.wgsl layout.
    pub draw_layout: wgpu::BindGroupLayout,
    /// args.wgsl `begin`.
    pub begin: wgpu::ComputePipeline,
    /// args.wgsl `args_visible`.
    pub args_visible: wgpu::ComputePipeline,
    /// args.wgsl `args_draw`.
    pub args_draw: wgpu::ComputePipeline,
    /// cull.wgsl `cull`.
    pub cull: wgpu::ComputePipeline,
    /// cull.wgsl `compact`.
    pub compact: wgpu::ComputePipeline,
    /// select.wgsl `select_prepare`.
    pub select_prepare: wgpu::ComputePipeline,
    /// select.wgsl `search_begin`.
    pub search_begin: wgpu::ComputePipeline,
    /// select.wgsl `search_probe`.
    pub search_probe: wgpu::ComputePipeline,
    /// select.wgsl `search_eval`.
    pub search_eval: wgpu::ComputePipeline,
    /// select.wgsl `search_update`.
    pub search_update: wgpu::ComputePipeline,
    /// select.wgsl `select_final`.
    pub select_final: wgpu::ComputePipeline,
    /// select.wgsl `paper_remainder`.
    pub paper_remainder: wgpu::ComputePipeline,
    /// select.wgsl `select_emit`.
    pub select_emit: wgpu::ComputePipeline,
    /// allocate.wgsl `allocate`.
    pub allocate: wgpu::ComputePipeline,
    /// generate.wgsl `generate`.
    pub generate: wgpu::ComputePipeline,
    /// skin.wgsl `skin`.
    pub skin: wgpu::ComputePipeline,
    /// The crowd's (and the ground's) draw.
    pub draw: wgpu::RenderPipeline,
    /// Whether the draw recomputes the CPU's barycentrics (the device has `PRIMITIVE_INDEX`).
    pub exact: bool,
}

impl Pipelines {
    /// Compiles every stage for `targets`.
    pub fn new(device: &wgpu::Device, targets: &TargetFormats) -> Pipelines {
        let c = wgpu::ShaderStages::COMPUTE;
        let exact = targets.exact && device.features().contains(wgpu::Features::PRIMITIVE_INDEX);
        let args_layout = bindings::layout(device, "args", c, ARGS);
        let args_group_layout = bindings::layout(device, "args group", c, ARGS_GROUP);
        let chunk_layout = bindings::layout(device, "chunk", c, CHUNK);
        let with_args = |l: &wgpu::BindGroupLayout, m: &wgpu::ShaderModule, e: &str| {
            compute_with_args(device, l, &args_group_layout, m, e)
        };
        let cull_layout = bindings::layout(device, "cull", c, CULL);
        let select_layout = bindings::layout(device, "select", c, SELECT);
        let allocate_layout = bindings::layout(device, "allocate", c, ALLOCATE);
        let generate_layout = bindings::layout(device, "generate", c, GENERATE);
        let skin_layout = bindings::layout(device, "skin", c, SKIN);
        let draw_layout =
            bindings::layout(device, "draw", wgpu::ShaderStages::VERTEX_FRAGMENT, DRAW);
        let args = Stage::Args.module(device);
        let cull = Stage::Cull.module(device);
        let select = Stage::Select.module(device);
        let allocate = Stage::Allocate.module(device);
        let generate = Stage::Generate.module(device);
        let skin = Stage::Skin.module(device);
        let sel = |e: &str| bindings::compute(device, &select_layout, &select, e);
        Pipelines {
            begin: with_args(&args_layout, &args, "begin"),
            args_visible: with_args(&args_layout, &args, "args_visible"),
            args_draw: with_args(&args_layout, &args, "args_draw"),
            cull: bindings::compute(device, &cull_layout, &cull, "cull"),
            compact: bindings::compute(device, &cull_layout, &cull, "compact"),
            select_prepare: sel("select_prepare"),
            search_begin: sel("search_begin"),
            search_probe: with_args(&select_layout, &select, "search_probe"),
            search_eval: sel("search_eval"),
            search_update: sel("search_update"),
            select_final: sel("select_final"),
            paper_remainder: sel("paper_remainder"),
            select_emit: sel("select_emit"),
            allocate: bindings::compute(device, &allocate_layout, &allocate, "allocate"),
            generate: compute_with_args(
                device,
                &generate_layout,
                &chunk_layout,
                &generate,
                "generate",
            ),
            skin: compute_with_args(device, &skin_layout, &chunk_layout, &skin, "skin"),
            draw: draw_pipeline(device, &draw_layout, targets, exact),
            exact,
            args_group_layout,
            chunk_layout,
            args_layout,
            cull_layout,
            select_layout,
            allocate_layout,
            generate_layout,
            skin_layout,
            draw_layout,
        }
    }
}

/// The vertex buffer layout of `FrameVertex` (48 bytes).
pub const FRAME_VERTEX_ATTRIBUTES: [wgpu::VertexAttribute; 6] = wgpu::vertex_attr_array![
    0 => Float32x3,
    1 => Uint32,
    2 => Float32x3,
    3 => Uint32,
    4 => Float32x2,
    5 => Uint32,
];

/// A compute pipeline whose layout has `group0` and `args` as group 1 (the args group of the
/// kernels that write dispatch arguments, or the chunk group of generate and skin).
fn compute_with_args(
    device: &wgpu::Device,
    group0: &wgpu::BindGroupLayout,
    args: &wgpu::BindGroupLayout,
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(entry),
        bind_group_layouts: &[Some(group0), Some(args)],
        immediate_size: 0,
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(&pl),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

fn draw_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    targets: &TargetFormats,
    exact: bool,
) -> wgpu::RenderPipeline {
    let module = crate::shaders::draw_module(device, exact);
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("draw"),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    let encode = !targets.color.is_srgb();
    let entry = match (encode, targets.id.is_some(), exact) {
        (false, false, false) => "fs_linear",
        (true, false, false) => "fs_encode",
        (false, true, false) => "fs_linear_id",
        (true, true, false) => "fs_encode_id",
        (false, false, true) => "fs_linear_exact",
        (true, false, true) => "fs_encode_exact",
        (false, true, true) => "fs_linear_id_exact",
        (true, true, true) => "fs_encode_id_exact",
    };
    let mut color_targets = vec![Some(wgpu::ColorTargetState {
        format: targets.color,
        blend: None,
        write_mask: wgpu::ColorWrites::ALL,
    })];
    if let Some(id) = targets.id {
        color_targets.push(Some(wgpu::ColorTargetState {
            format: id,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        }));
    }
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("crowd draw"),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<FrameVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &FRAME_VERTEX_ATTRIBUTES,
            })],
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            strip_index_format: None,
            front_face: wgpu::FrontFace::Ccw,
            // facing is decided per triangle in the fragment shader, as the CPU does
            cull_mode: None,
            unclipped_depth: false,
            polygon_mode: wgpu::PolygonMode::Fill,
            conservative: false,
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: targets.depth,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        }),
        multisample: wgpu::MultisampleState {
            count: targets.sample_count,
            mask: !0,
            alpha_to_coverage_enabled: false,
        },
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            targets: &color_targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}
