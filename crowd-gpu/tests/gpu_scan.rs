//! The portable reduce-then-scan on its own: exclusive prefix sums (four saturating u32 lanes, the
//! plan scan's mode) over more than 1024^2 elements, so that three levels run, and a u64 total (the
//! budget searches' mode) that carries across 32 bits; both against sums on the CPU.

use crowd_core::scene::rng::SplitMix64;
use crowd_gpu::device::test_context;
use crowd_gpu::layout::words::*;
use crowd_gpu::pipelines::{Pipelines, TargetFormats};
use crowd_gpu::readback::read_pod;
use crowd_gpu::scan::{levels_for, ScanKind, Scans};
use wgpu::util::DeviceExt;

#[test]
fn three_level_scan_and_u64_total_match_the_cpu() {
    let Some(ctx) = test_context("three_level_scan_and_u64_total_match_the_cpu") else {
        return;
    };
    let (device, queue) = (&ctx.device, &ctx.queue);
    let n: u32 = 1024 * 1024 + 4321;
    assert_eq!(levels_for(n).0.len(), 3);
    let mut rng = SplitMix64::new(5);
    let data: Vec<[u32; 4]> = (0..n)
        .map(|_| {
            let flag = (rng.next_u64() & 1) as u32;
            [flag, rng.below(5000) as u32, rng.below(30000) as u32, 0]
        })
        .collect();
    let usage =
        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    let elements = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("elements"),
        contents: bytemuck::cast_slice(&data),
        usage,
    });
    let mut words = vec![0u32; STATE_WORDS as usize];
    words[T_VISIBLE as usize] = n; // the plan scan's count word
    let state = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("state"),
        contents: bytemuck::cast_slice(&words),
        usage,
    });
    let args = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("args"),
        size: ARGS_WORDS as u64 * 4,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT,
        mapped_at_creation: false,
    });
    let pipelines = Pipelines::new(
        device,
        &TargetFormats {
            color: wgpu::TextureFormat::Rgba8Unorm,
            depth: wgpu::TextureFormat::Depth32Float,
            id: None,
            sample_count: 1,
            exact: false,
        },
    );
    let args_group = crowd_gpu::bindings::group(
        device,
        "args",
        &pipelines.args_group_layout,
        &[args.as_entire_binding()],
    );
    let scans = Scans::new(device, n, &elements, &state, &pipelines.args_group_layout);
    let run = |kind: ScanKind, total_only: bool| {
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            scans.encode(&mut pass, &args, &args_group, kind, total_only);
        }
        queue.submit([encoder.finish()]);
    };

    // the u64 total first (it leaves the elements as they are): x and y lanes as one u64
    run(ScanKind::SumAll, true);
    let st: Vec<u32> = read_pod(device, queue, &state, 0, STATE_WORDS as u64, "state").unwrap();
    let want: u64 = data
        .iter()
        .map(|e| e[0] as u64 | (e[1] as u64) << 32)
        .fold(0u64, u64::wrapping_add);
    let got = st[T_SUM as usize] as u64 | (st[T_SUM as usize + 1] as u64) << 32;
    assert_eq!(got, want, "u64 total");

    run(ScanKind::Plan, false);
    let out: Vec<[u32; 4]> = read_pod(device, queue, &elements, 0, n as u64, "elements").unwrap();
    let st: Vec<u32> = read_pod(device, queue, &state, 0, STATE_WORDS as u64, "state").unwrap();
    let mut sum = [0u32; 4];
    for (i, (e, o)) in data.iter().zip(&out).enumerate() {
        assert_eq!(*o, sum, "element {i}");
        for k in 0..4 {
            sum[k] = sum[k].saturating_add(e[k]);
        }
    }
    assert_eq!(st[T_PLAN as usize..T_PLAN as usize + 4], sum, "total");
    eprintln!("scanned {n} elements in 3 levels; totals {sum:?}, u64 total {want}");
}
