//! Blocking reads of GPU buffers (for the headless helper, tests and the CLI; an app reads the stats
//! a frame late instead, see [`crate::stats`]).

use crate::error::{GpuError, Result};

/// Copies `size` bytes of `buffer` from `offset` to the CPU and waits for them. `offset` and `size`
/// are rounded out to multiples of 4 internally; the bytes asked for are returned.
pub fn read_buffer(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    buffer: &wgpu::Buffer,
    offset: u64,
    size: u64,
    what: &'static str,
) -> Result<Vec<u8>> {
    if size == 0 {
        return Ok(Vec::new());
    }
    let start = offset & !3;
    let end = (offset + size).div_ceil(4) * 4;
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(what),
        size: end - start,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder =
        device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(what) });
    encoder.copy_buffer_to_buffer(buffer, start, &staging, 0, end - start);
    queue.submit([encoder.finish()]);
    map_blocking(device, &staging, what)?;
    let view = staging
        .slice(..)
        .get_mapped_range()
        .map_err(|e| GpuError::Readback {
            what,
            message: e.to_string(),
        })?;
    let skip = (offset - start) as usize;
    let out = view[skip..skip + size as usize].to_vec();
    drop(view);
    staging.unmap();
    Ok(out)
}

/// Maps all of `buffer` for reading and waits until it is.
pub fn map_blocking(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    what: &'static str,
) -> Result<()> {
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Readback {
            what,
            message: e.to_string(),
        })?;
    match rx.recv() {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(GpuError::Readback {
            what,
            message: e.to_string(),
        }),
        Err(_) => Err(GpuError::Readback {
            what,
            message: "the map callback never ran".into(),
        }),
    }
}

/// `read_buffer` as a vector of `T`.
pub fn read_pod<T: bytemuck::Pod>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    buffer: &wgpu::Buffer,
    first: u64,
    count: u64,
    what: &'static str,
) -> Result<Vec<T>> {
    let size = std::mem::size_of::<T>() as u64;
    let bytes = read_buffer(device, queue, buffer, first * size, count * size, what)?;
    Ok(bytemuck::pod_collect_to_vec(&bytes))
}
