//! The CPU backend as the comparison drives it: `crowd_cpu::frame::CpuCrowd` for the plan, the
//! buffers and the image (`crowd_cpu::raster`); [`rasterize`] draws any frame buffers the same way.

use super::backend::{Backend, FrameImage, FrameOutput, FrameRequest};
use super::reference::image_of;
use super::ValidateError;
use crowd_core::anim::SkinMethod;
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord};
use crowd_core::pool::CharacterPool;
use crowd_core::scene::Camera;
use crowd_cpu::frame::{CpuConfig, CpuCrowd, RenderOptions};
use crowd_cpu::raster::{FrameInput, Ground, GroundMesh, Lighting, Rasterizer, RenderTarget};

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
    let ground = GroundMesh::under_camera(camera, &Ground::default());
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

/// The CPU backend: one `CpuCrowd` per skinning method (the method is fixed at construction).
#[derive(Debug)]
pub struct Cpu {
    pool: CharacterPool,
    linear: Option<CpuCrowd>,
    dual_quat: Option<CpuCrowd>,
}

impl Cpu {
    /// A CPU backend over `pool`.
    pub fn new(pool: CharacterPool) -> Result<Self, ValidateError> {
        Ok(Cpu {
            pool,
            linear: None,
            dual_quat: None,
        })
    }

    fn crowd(&mut self, method: SkinMethod) -> Result<&mut CpuCrowd, ValidateError> {
        let slot = match method {
            SkinMethod::Linear => &mut self.linear,
            SkinMethod::DualQuat => &mut self.dual_quat,
        };
        if slot.is_none() {
            let config = CpuConfig {
                skin: method,
                ..CpuConfig::default()
            };
            *slot = Some(CpuCrowd::new(self.pool.clone(), config).map_err(cpu_err)?);
        }
        Ok(slot.as_mut().expect("made above"))
    }
}

impl Backend for Cpu {
    fn name(&self) -> String {
        "cpu (crowd_cpu::frame + crowd_cpu::raster)".into()
    }

    fn frame(&mut self, request: &FrameRequest<'_>) -> Result<FrameOutput, ValidateError> {
        let name = self.name();
        let crowd = self.crowd(request.method)?;
        crowd.set_policy(request.policy, request.budget);
        crowd
            .update(request.instances, &request.camera, request.time)
            .map_err(cpu_err)?;
        let image = if request.image {
            let cam = request.camera;
            let mut target = RenderTarget::new(cam.width, cam.height).map_err(cpu_err)?;
            crowd
                .render(&mut target, &RenderOptions::default())
                .map_err(cpu_err)?;
            Some(image_of(&target))
        } else {
            None
        };
        Ok(FrameOutput {
            backend: name,
            plan: crowd.plan().clone(),
            vertices: crowd.vertices().to_vec(),
            indices: crowd.indices().to_vec(),
            image,
            ..FrameOutput::default()
        })
    }
}
