//! The frame stats (visible, vertices, triangles, overflow) read back a frame or more late without
//! stalling: a small ring of mappable buffers; each frame copies its stats into a free one, maps it
//! after the submit, and the app takes the newest finished one.

use crate::layout::FrameStats;
use std::sync::{Arc, Mutex};

const RING: usize = 3;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SlotState {
    Free,
    /// A copy was recorded for frame `n`; not yet submitted-and-mapped.
    Copied(u64),
    /// map_async was called for frame `n`.
    Mapping(u64),
}

/// The ring of stats readback buffers.
pub struct StatsRing {
    buffers: Vec<wgpu::Buffer>,
    states: Vec<SlotState>,
    done: Arc<Mutex<Vec<Option<u64>>>>,
    latest: Option<(u64, FrameStats)>,
}

impl StatsRing {
    /// Three 16-byte mappable buffers.
    pub fn new(device: &wgpu::Device) -> StatsRing {
        StatsRing {
            buffers: (0..RING)
                .map(|_| {
                    device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("crowd stats readback"),
                        size: 16,
                        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    })
                })
                .collect(),
            states: vec![SlotState::Free; RING],
            done: Arc::new(Mutex::new(vec![None; RING])),
            latest: None,
        }
    }

    /// Records the copy of frame `frame`'s stats (`size` 16 bytes at `offset` of `state`) into a free
    /// buffer; does nothing when none is free (the app is reading slower than it renders).
    pub fn record(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        state: &wgpu::Buffer,
        offset: u64,
        frame: u64,
    ) {
        if let Some(i) = self.states.iter().position(|s| *s == SlotState::Free) {
            encoder.copy_buffer_to_buffer(state, offset, &self.buffers[i], 0, 16);
            self.states[i] = SlotState::Copied(frame);
        }
    }

    /// Starts mapping the copies recorded before `before_frame` (their command buffers have been
    /// submitted by then) and collects finished ones. Never blocks.
    pub fn pump(&mut self, device: &wgpu::Device, before_frame: u64) {
        for i in 0..RING {
            if let SlotState::Copied(f) = self.states[i] {
                if f < before_frame {
                    let done = self.done.clone();
                    self.buffers[i]
                        .slice(..)
                        .map_async(wgpu::MapMode::Read, move |r| {
                            if r.is_ok() {
                                if let Ok(mut d) = done.lock() {
                                    d[i] = Some(f);
                                }
                            }
                        });
                    self.states[i] = SlotState::Mapping(f);
                }
            }
        }
        let _ = device.poll(wgpu::PollType::Poll);
        let finished: Vec<(usize, u64)> = match self.done.lock() {
            Ok(mut d) => (0..RING)
                .filter_map(|i| d[i].take().map(|f| (i, f)))
                .collect(),
            Err(_) => Vec::new(),
        };
        for (i, f) in finished {
            let stats = self.buffers[i]
                .slice(..)
                .get_mapped_range()
                .ok()
                .map(|v| bytemuck::pod_read_unaligned::<FrameStats>(&v[..16]));
            self.buffers[i].unmap();
            self.states[i] = SlotState::Free;
            if let Some(s) = stats {
                if self.latest.is_none_or(|(lf, _)| f > lf) {
                    self.latest = Some((f, s));
                }
            }
        }
    }

    /// The newest stats that have arrived, with their frame number.
    pub fn latest(&self) -> Option<(u64, FrameStats)> {
        self.latest
    }
}
