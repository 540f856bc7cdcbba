//! The reduce-then-scan prefix sums of `shaders/scan.wgsl`: the level structure for a capacity, one
//! bind group per (scan, level), and the dispatches that run a scan inside a compute pass.

use crate::bindings::{self, Slot};
use crate::device::SCAN_BLOCK;
use crate::layout::words::*;
use crate::layout::ScanParams;
use crate::shaders::Stage;
use wgpu::util::DeviceExt;

/// The scans a frame runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanKind {
    /// The cull flags over the instances (exclusive: compaction positions).
    Cull,
    /// The plan elements (flag, n, 3t) over the candidates, saturating.
    Plan,
    /// A level sum over every candidate (u64).
    SumAll,
    /// A level sum over a search round's candidates (u64).
    SumRound,
}

impl ScanKind {
    const ALL: [ScanKind; 4] = [
        ScanKind::Cull,
        ScanKind::Plan,
        ScanKind::SumAll,
        ScanKind::SumRound,
    ];

    fn index(self) -> usize {
        self as usize
    }

    /// (count word, total word, argument slot, mode).
    fn params(self) -> (u32, u32, u32, u32) {
        match self {
            ScanKind::Cull => (S_INSTANCES, T_VISIBLE, 0, 0),
            ScanKind::Plan => (T_VISIBLE, T_PLAN, 1, 2),
            ScanKind::SumAll => (T_VISIBLE, T_SUM, 2, 1),
            ScanKind::SumRound => (B_COUNT, T_SUM, 2, 1),
        }
    }
}

/// The levels of a scan of up to `capacity` elements: element counts per level (the last one fits
/// one workgroup) and each level's offset in the scratch buffer (level 0 is the data buffer).
pub fn levels_for(capacity: u32) -> (Vec<u32>, Vec<u32>) {
    let mut counts = vec![capacity.max(1)];
    while *counts.last().unwrap() > SCAN_BLOCK {
        let c = counts.last().unwrap().div_ceil(SCAN_BLOCK);
        counts.push(c);
    }
    let mut offsets = vec![0u32; counts.len()];
    let mut at = 0;
    for l in 1..counts.len() {
        offsets[l] = at;
        at += counts[l];
    }
    (counts, offsets)
}

/// The scan pipelines and bind groups of one frame's buffers.
pub struct Scans {
    levels: u32,
    reduce: wgpu::ComputePipeline,
    scan_top: wgpu::ComputePipeline,
    total_top: wgpu::ComputePipeline,
    scan_down: wgpu::ComputePipeline,
    scan_args: wgpu::ComputePipeline,
    /// `groups[kind][level]`.
    groups: Vec<Vec<wgpu::BindGroup>>,
    _params: wgpu::Buffer,
    /// The scratch buffer for levels above 0.
    pub scratch: wgpu::Buffer,
}

impl Scans {
    /// Scans over `elements` (capacity `capacity` `vec4<u32>`) with counts and totals in `state`; the
    /// dispatch arguments go to the args buffer bound through `args_group_layout`.
    pub fn new(
        device: &wgpu::Device,
        capacity: u32,
        elements: &wgpu::Buffer,
        state: &wgpu::Buffer,
        args_group_layout: &wgpu::BindGroupLayout,
    ) -> Scans {
        let (counts, offsets) = levels_for(capacity);
        let levels = counts.len() as u32;
        assert!(
            levels <= MAX_SCAN_LEVELS,
            "scan capacity {capacity} too large"
        );
        let scratch_len: u32 = counts[1..].iter().sum::<u32>().max(1);
        let scratch = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("scan scratch"),
            size: scratch_len as u64 * 16,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let align =
            48u64.next_multiple_of(device.limits().min_uniform_buffer_offset_alignment as u64);
        let entries = ScanKind::ALL.len() as u64 * levels as u64;
        let mut bytes = vec![0u8; (entries * align) as usize];
        for kind in ScanKind::ALL {
            let (count_word, total_word, slot, mode) = kind.params();
            for level in 0..levels {
                let p = ScanParams {
                    level,
                    levels,
                    count_word,
                    total_word,
                    args_word: A_SCAN + slot * 4 * MAX_SCAN_LEVELS,
                    mode,
                    _pad0: 0,
                    _pad1: 0,
                    offsets: std::array::from_fn(|l| offsets.get(l).copied().unwrap_or(0)),
                };
                let at = ((kind.index() as u64 * levels as u64 + level as u64) * align) as usize;
                bytes[at..at + 48].copy_from_slice(bytemuck::bytes_of(&p));
            }
        }
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("scan params"),
            contents: &bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let layout = bindings::layout(
            device,
            "scan",
            wgpu::ShaderStages::COMPUTE,
            &[
                Slot::Uniform,
                Slot::ReadWrite,
                Slot::ReadWrite,
                Slot::ReadWrite,
            ],
        );
        let groups = ScanKind::ALL
            .iter()
            .map(|kind| {
                (0..levels)
                    .map(|level| {
                        let at = (kind.index() as u64 * levels as u64 + level as u64) * align;
                        bindings::group(
                            device,
                            "scan",
                            &layout,
                            &[
                                wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                    buffer: &params,
                                    offset: at,
                                    size: wgpu::BufferSize::new(48),
                                }),
                                elements.as_entire_binding(),
                                scratch.as_entire_binding(),
                                state.as_entire_binding(),
                            ],
                        )
                    })
                    .collect()
            })
            .collect();
        let module = Stage::Scan.module(device);
        Scans {
            levels,
            reduce: bindings::compute(device, &layout, &module, "reduce"),
            scan_top: bindings::compute(device, &layout, &module, "scan_top"),
            total_top: bindings::compute(device, &layout, &module, "total_top"),
            scan_down: bindings::compute(device, &layout, &module, "scan_down"),
            scan_args: {
                let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("scan_args"),
                    bind_group_layouts: &[Some(&layout), Some(args_group_layout)],
                    immediate_size: 0,
                });
                device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("scan_args"),
                    layout: Some(&pl),
                    module: &module,
                    entry_point: Some("scan_args"),
                    compilation_options: Default::default(),
                    cache: None,
                })
            },
            groups,
            _params: params,
            scratch,
        }
    }

    /// Records a scan of `kind` into `pass`: the exclusive prefix sum in place and the total in the
    /// state buffer, or with `total_only` the total alone (level 0 is left as it was).
    pub fn encode(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        args: &wgpu::Buffer,
        args_group: &wgpu::BindGroup,
        kind: ScanKind,
        total_only: bool,
    ) {
        let groups = &self.groups[kind.index()];
        let (_, _, slot, _) = kind.params();
        let args_at = |level: u32| ((A_SCAN + slot * 4 * MAX_SCAN_LEVELS + 4 * level) * 4) as u64;
        pass.set_pipeline(&self.scan_args);
        pass.set_bind_group(0, &groups[0], &[]);
        pass.set_bind_group(1, args_group, &[]);
        pass.dispatch_workgroups(1, 1, 1);
        // the args buffer must not stay bound while it is the indirect argument
        pass.set_bind_group(1, None, &[]);
        let top = self.levels - 1;
        pass.set_pipeline(&self.reduce);
        for level in 0..top {
            pass.set_bind_group(0, &groups[level as usize], &[]);
            pass.dispatch_workgroups_indirect(args, args_at(level));
        }
        if total_only {
            pass.set_pipeline(&self.total_top);
            pass.set_bind_group(0, &groups[top as usize], &[]);
            pass.dispatch_workgroups(1, 1, 1);
            return;
        }
        pass.set_pipeline(&self.scan_top);
        pass.set_bind_group(0, &groups[top as usize], &[]);
        pass.dispatch_workgroups(1, 1, 1);
        pass.set_pipeline(&self.scan_down);
        for level in (0..top).rev() {
            pass.set_bind_group(0, &groups[level as usize], &[]);
            pass.dispatch_workgroups_indirect(args, args_at(level));
        }
    }
}
