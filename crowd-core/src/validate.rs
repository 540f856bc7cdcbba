//! The checks every character passes before it joins a pool, imported or generated alike.

use crate::character::Character;
use crate::error::{CoreError, Result};
use crate::mesh::MAX_INFLUENCES;

/// Most joints one character may have (the palette's per-character limit).
pub const MAX_JOINTS: usize = 256;

/// Tolerance on the sum of a vertex's skin weights.
pub const WEIGHT_SUM_TOLERANCE: f32 = 1e-3;

/// Checks every invariant the pipeline relies on; the error names `character.name` and what is wrong.
pub fn validate(c: &Character) -> Result<()> {
    let m = &c.mesh;
    let ctx = || c.name.clone();
    let n = m.positions.len();
    let lens = [
        ("normals", m.normals.len()),
        ("uvs", m.uvs.len()),
        ("joints", m.joints.len()),
        ("weights", m.weights.len()),
        ("vertex_materials", m.vertex_materials.len()),
        ("source_index", m.source_index.len()),
        ("seams.group_of", m.seams.group_of.len()),
    ];
    for (name, len) in lens {
        if len != n {
            return Err(CoreError::invalid(
                ctx(),
                format!("{name} has {len} entries for {n} vertices"),
            ));
        }
    }
    if n > u32::MAX as usize / 2 {
        return Err(CoreError::Limit {
            context: ctx(),
            what: "vertex count".into(),
            limit: u32::MAX as u64 / 2,
        });
    }
    let joints = c.skeleton.joint_count();
    if joints == 0 {
        return Err(CoreError::invalid(ctx(), "skeleton has no joints"));
    }
    if joints > MAX_JOINTS {
        return Err(CoreError::Limit {
            context: ctx(),
            what: format!("joint count {joints}"),
            limit: MAX_JOINTS as u64,
        });
    }
    for (i, p) in m.positions.iter().enumerate() {
        if !p.is_finite() {
            return Err(CoreError::invalid(
                ctx(),
                format!("vertex {i} has a non-finite position {p}"),
            ));
        }
    }
    for (i, nrm) in m.normals.iter().enumerate() {
        if !nrm.is_finite() || (nrm.length() - 1.0).abs() > 1e-3 {
            return Err(CoreError::invalid(
                ctx(),
                format!("vertex {i} has a normal that is not unit length: {nrm}"),
            ));
        }
    }
    for (i, (js, ws)) in m.joints.iter().zip(&m.weights).enumerate() {
        let sum: f32 = ws.iter().sum();
        if !sum.is_finite()
            || (sum - 1.0).abs() > WEIGHT_SUM_TOLERANCE
            || ws.iter().any(|w| *w < 0.0)
        {
            return Err(CoreError::invalid(
                ctx(),
                format!("vertex {i} has weights {ws:?} that do not sum to 1"),
            ));
        }
        for k in 0..MAX_INFLUENCES {
            if ws[k] > 0.0 && js[k] as usize >= joints {
                return Err(CoreError::invalid(
                    ctx(),
                    format!("vertex {i} names joint {} of {joints}", js[k]),
                ));
            }
        }
    }
    for (t, tri) in m.triangles.iter().enumerate() {
        if tri.iter().any(|&v| v as usize >= n) {
            return Err(CoreError::invalid(
                ctx(),
                format!("triangle {t} has index {tri:?} beyond {n} vertices"),
            ));
        }
        let mat = m.vertex_materials[tri[0] as usize];
        if tri.iter().any(|&v| m.vertex_materials[v as usize] != mat) {
            return Err(CoreError::invalid(
                ctx(),
                format!("triangle {t} spans several materials"),
            ));
        }
    }
    for (v, &mat) in m.vertex_materials.iter().enumerate() {
        if mat as usize >= c.materials.len() {
            return Err(CoreError::invalid(
                ctx(),
                format!("vertex {v} uses material {mat} of {}", c.materials.len()),
            ));
        }
    }
    for (j, p) in c.skeleton.parents.iter().enumerate() {
        if let Some(p) = p {
            if *p as usize >= joints || *p as usize == j {
                return Err(CoreError::invalid(
                    ctx(),
                    format!("joint {j} has parent {p}"),
                ));
            }
        }
    }
    // A cycle in the hierarchy would hang pose evaluation: walk up from every joint.
    for j in 0..joints {
        let (mut k, mut steps) = (j, 0);
        while let Some(p) = c.skeleton.parents[k] {
            k = p as usize;
            steps += 1;
            if steps > joints {
                return Err(CoreError::invalid(
                    ctx(),
                    format!("joint {j} is in a parent cycle"),
                ));
            }
        }
    }
    for clip in &c.clips {
        for ch in &clip.channels {
            if ch.joint as usize >= joints {
                return Err(CoreError::invalid(
                    ctx(),
                    format!("clip {} animates joint {} of {joints}", clip.name, ch.joint),
                ));
            }
            let per_key = if ch.interpolation == crate::clip::Interpolation::CubicSpline {
                3
            } else {
                1
            };
            if ch.values.len() != ch.times.len() * per_key || ch.times.is_empty() {
                return Err(CoreError::invalid(
                    ctx(),
                    format!(
                        "clip {} has a channel with {} times and {} values",
                        clip.name,
                        ch.times.len(),
                        ch.values.len()
                    ),
                ));
            }
            if ch
                .times
                .windows(2)
                .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
                || ch.times.iter().any(|t| !t.is_finite() || *t < 0.0)
            {
                return Err(CoreError::invalid(
                    ctx(),
                    format!("clip {} has key times that are not increasing", clip.name),
                ));
            }
        }
    }
    Ok(())
}
