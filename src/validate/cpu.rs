//! The CPU backend as the comparison drives it: `crowd_cpu::frame::CpuCrowd` for the plan and the
//! buffers, `crowd_cpu::raster` for the image. CpuCrowd skins with LBS; for DQS the frame vertex
//! buffer is re-skinned from the CPU's own plan with `crowd_cpu::skin` (the CPU's DQS kernels).

use super::backend::{Backend, FrameImage, FrameOutput, FrameRequest};
use super::reference::{clip_of, image_of};
use super::ValidateError;
use crowd_core::anim::SkinMethod;
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord};
use crowd_core::pool::CharacterPool;
use crowd_core::scene::instance::{clip_time, origin_relative};
use crowd_core::scene::Camera;
use crowd_cpu::frame::{CpuConfig, CpuCrowd, RenderOptions};
use crowd_cpu::raster::{FrameInput, Ground, GroundMesh, Lighting, Rasterizer, RenderTarget};
use crowd_cpu::skin::{pose_palette, skin_frame, DqsTable, PaletteScratch, Placement, SkinJob};
use glam::Quat;

/// Draws `vertices` / `indices` as `CpuCrowd::render` does (default light, instance tints
/// multiplied, the ground square around the camera), onto a target of the camera's size.
pub fn rasterize(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    plan: &FramePlan,
    vertices: &[FrameVertex],
    indices: &[u32],
    camera: &Camera,
) -> Result<FrameImage, ValidateError> {
    let tints: Vec<[f32; 4]> = plan
        .instances
        .iter()
        .map(|e| instances[e.id as usize].tint)
        .collect();
    let mut input = FrameInput::new(
        vertices,
        indices,
        &pool.materials,
        &pool.textures,
        &tints,
        camera.view_proj_relative(),
    );
    let lighting = Lighting::default();
    input.lighting = lighting;
    let ground = GroundMesh::around_camera(
        camera.position,
        &Ground {
            half_extent: camera.far,
            ..Ground::default()
        },
    );
    input.ground = Some(&ground);
    let mut target = RenderTarget::new(camera.width, camera.height).map_err(cpu_err)?;
    target.clear_to(&lighting);
    Rasterizer::new()
        .draw(&mut target, &input)
        .map_err(cpu_err)?;
    Ok(image_of(&target))
}

fn cpu_err(e: impl std::fmt::Display) -> ValidateError {
    ValidateError::Backend {
        backend: "cpu".into(),
        what: e.to_string(),
    }
}

/// The CPU backend.
#[derive(Debug)]
pub struct Cpu {
    crowd: CpuCrowd,
    dqs: Option<DqsTable>,
}

impl Cpu {
    /// A CPU backend over `pool`.
    pub fn new(pool: CharacterPool) -> Result<Self, ValidateError> {
        Ok(Cpu {
            crowd: CpuCrowd::new(pool, CpuConfig::default()).map_err(cpu_err)?,
            dqs: None,
        })
    }

    /// Re-skins the last frame with DQS into `out` from the CPU's plan.
    fn skin_dqs(&mut self, request: &FrameRequest<'_>, out: &mut [FrameVertex]) {
        let pool = self.crowd.pool();
        let dqs = self.dqs.get_or_insert_with(|| DqsTable::new(pool));
        let plan = self.crowd.plan();
        let eye = request.camera.position;
        let mut scratch: Vec<PaletteScratch> = Vec::with_capacity(plan.instances.len());
        for e in &plan.instances {
            let inst = &request.instances[e.id as usize];
            let mut s = PaletteScratch::default();
            if let Some(clip) = clip_of(pool, inst) {
                let placement = Placement {
                    rotation: Quat::from_rotation_y(inst.heading),
                    scale: inst.scale,
                    translation: origin_relative(inst, eye, request.time),
                };
                pose_palette(
                    pool,
                    Some(dqs),
                    clip,
                    clip_time(inst, request.time),
                    &placement,
                    SkinMethod::DualQuat,
                    &mut s,
                );
            }
            scratch.push(s);
        }
        let jobs: Vec<SkinJob<'_>> = plan
            .instances
            .iter()
            .zip(&scratch)
            .enumerate()
            .map(|(slot, (e, s))| {
                let ch = request.instances[e.id as usize].character as usize;
                SkinJob {
                    vertices: &pool.vertices_of(ch)[..e.n as usize],
                    palette: s.palette(SkinMethod::DualQuat),
                    out_offset: e.vertex_offset as usize,
                    slot: slot as u32,
                }
            })
            .collect();
        // The jobs come from the CPU's own plan: in order, in range.
        let _ = skin_frame(&jobs, out);
    }
}

impl Backend for Cpu {
    fn name(&self) -> String {
        "cpu (crowd_cpu::frame + crowd_cpu::raster)".into()
    }

    fn frame(&mut self, request: &FrameRequest<'_>) -> Result<FrameOutput, ValidateError> {
        self.crowd.set_policy(request.policy, request.budget);
        self.crowd
            .update(request.instances, &request.camera, request.time)
            .map_err(cpu_err)?;
        let plan = self.crowd.plan().clone();
        let mut vertices = self.crowd.vertices().to_vec();
        if request.method == SkinMethod::DualQuat {
            self.skin_dqs(request, &mut vertices);
        }
        let indices = self.crowd.indices().to_vec();
        let image = if !request.image {
            None
        } else if request.method == SkinMethod::Linear {
            let cam = request.camera;
            let mut target = RenderTarget::new(cam.width, cam.height).map_err(cpu_err)?;
            self.crowd
                .render(&mut target, &RenderOptions::default())
                .map_err(cpu_err)?;
            Some(image_of(&target))
        } else {
            Some(rasterize(
                self.crowd.pool(),
                request.instances,
                &plan,
                &vertices,
                &indices,
                &request.camera,
            )?)
        };
        Ok(FrameOutput {
            backend: self.name(),
            plan,
            vertices,
            indices,
            image,
        })
    }
}
