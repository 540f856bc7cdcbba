//! GPU time per stage from timestamp queries, where the device has `TIMESTAMP_QUERY`: each stage is
//! its own compute pass (the raster its render pass) with writes at its beginning and end.

use crate::error::Result;
use crate::readback;

/// The stages timed, in frame order (DESIGN.md "Interfaces": the keys under `ms`).
pub const STAGES: [&str; 6] = ["cull", "select", "allocate", "generate", "skin", "raster"];
/// Index of the raster stage in [`STAGES`].
pub const RASTER: usize = 5;

/// Milliseconds of GPU time per stage of one frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageTimings {
    /// `(stage name, milliseconds)` in frame order; a stage that did not run is absent.
    pub ms: Vec<(&'static str, f64)>,
}

impl StageTimings {
    /// The sum of the stages.
    pub fn total(&self) -> f64 {
        self.ms.iter().map(|(_, t)| t).sum()
    }

    /// The time of `stage`.
    pub fn get(&self, stage: &str) -> Option<f64> {
        self.ms.iter().find(|(s, _)| *s == stage).map(|(_, t)| *t)
    }
}

/// The query set and its resolve buffer.
pub struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    period_ns: f64,
}

impl Timestamps {
    /// Timestamps when the device has them.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Timestamps> {
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let count = 2 * STAGES.len() as u32;
        let set = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("crowd stage timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count,
        });
        let resolve = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("crowd timestamps"),
            size: count as u64 * 8,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Some(Timestamps {
            set,
            resolve,
            period_ns: queue.get_timestamp_period() as f64,
        })
    }

    /// The writes of compute stage `stage` (index into [`STAGES`]).
    pub fn compute_writes(&self, stage: usize) -> wgpu::ComputePassTimestampWrites<'_> {
        wgpu::ComputePassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * stage as u32),
            end_of_pass_write_index: Some(2 * stage as u32 + 1),
        }
    }

    /// The writes for the render pass that draws the crowd.
    pub fn render_writes(&self) -> wgpu::RenderPassTimestampWrites<'_> {
        wgpu::RenderPassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * RASTER as u32),
            end_of_pass_write_index: Some(2 * RASTER as u32 + 1),
        }
    }

    /// Resolves the queries into the resolve buffer (record after the frame's passes).
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.set, 0..2 * STAGES.len() as u32, &self.resolve, 0);
    }

    /// Reads the resolved times (blocking); `ran[i]` says whether stage i ran this frame.
    pub fn read(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        ran: &[bool; 6],
    ) -> Result<StageTimings> {
        let ticks: Vec<u64> = readback::read_pod(
            device,
            queue,
            &self.resolve,
            0,
            2 * STAGES.len() as u64,
            "timestamps",
        )?;
        let ms = STAGES
            .iter()
            .enumerate()
            .filter(|(i, _)| ran[*i])
            .map(|(i, &s)| {
                let d = ticks[2 * i + 1].saturating_sub(ticks[2 * i]);
                (s, d as f64 * self.period_ns / 1e6)
            })
            .collect();
        Ok(StageTimings { ms })
    }
}
