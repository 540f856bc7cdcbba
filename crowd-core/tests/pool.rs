//! The character pool (issue 2, item 5): built from several characters (procedural kinds at several
//! details, a textured one, a static one without clips), each character reads back exactly as it went
//! in, vertices in LOD order; bad entries are errors; and the `#[repr(C)]` layouts that the shaders
//! rely on are pinned field by field.

use crowd_core::anim::{bake_all, BakeOptions, BakedClip, REST_CLIP_NAME};
use crowd_core::clip::Clip;
use crowd_core::frame::{FrameVertex, InstanceRecord};
use crowd_core::lod::{self, LodMesh, LodOptions};
use crowd_core::material::{Texture, WrapMode};
use crowd_core::math::Sphere;
use crowd_core::pool::{
    wrap_code, CharacterPool, CharacterRecord, ClipRecord, MaterialRecord, PaletteMatrix,
    PoolEntry, PoolVertex,
};
use crowd_core::procedural::{self, ProceduralKind};
use crowd_core::{Character, Skeleton};
use glam::{Mat4, Quat, Vec3};
use std::mem::{offset_of, size_of};

/// A stand-in bake (the real one is exercised too): `frames` frames of the rest pose, each joint's
/// matrix a translation by (frame, joint) so that a palette read from the wrong place shows.
fn placeholder_bake(c: &Character, clip: &Clip, frames: u32) -> BakedClip {
    let joints = c.skeleton.joint_count() as u32;
    BakedClip {
        rate_hz: (frames - 1) as f32 / clip.duration.max(1e-3),
        frame_count: frames,
        joint_count: joints,
        matrices: (0..frames * joints)
            .map(|i| {
                Mat4::from_translation(Vec3::new((i / joints) as f32, (i % joints) as f32, 0.5))
            })
            .collect(),
        max_error: 0.001,
        bounds: Sphere::around(c.mesh.positions.iter().copied()),
        bounds_box: [Vec3::splat(-1e3), Vec3::splat(1e3)],
        interval_boxes: Vec::new(),
    }
}

/// A LOD whose vertex order is reversed (a real LOD order is a permutation too), triangles renumbered.
fn reversed_lod(c: &Character) -> LodMesh {
    let mut lod = LodMesh::full_only(&c.mesh);
    let v = c.mesh.vertex_count() as u32;
    lod.vertex_order = (0..v).rev().collect();
    lod.triangles = c
        .mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| v - 1 - i))
        .collect();
    lod
}

/// A copy of a procedural character with a texture on its second material.
fn textured(mut c: Character) -> Character {
    c.name = format!("{}-textured", c.name);
    c.materials[1].texture = Some(Texture {
        width: 2,
        height: 2,
        rgba8: vec![
            255, 0, 0, 255, 0, 255, 0, 255, 0, 0, 255, 255, 255, 255, 255, 255,
        ],
        wrap_u: WrapMode::ClampToEdge,
        wrap_v: WrapMode::MirroredRepeat,
    });
    c.materials[0].double_sided = true;
    c
}

/// A static character: one joint, no clips (as an OBJ import gives).
fn static_character() -> Character {
    let mut c = procedural::quadruped(500).unwrap();
    c.name = "statue".into();
    c.skeleton = Skeleton::single();
    c.clips.clear();
    for (j, w) in c.mesh.joints.iter_mut().zip(c.mesh.weights.iter_mut()) {
        *j = [0; 4];
        *w = [1.0, 0.0, 0.0, 0.0];
    }
    c.mesh.flat_shaded = true;
    c
}

struct Input {
    character: Character,
    lod: LodMesh,
    baked: Vec<BakedClip>,
}

fn inputs() -> Vec<Input> {
    let opts = BakeOptions::default();
    let human = procedural::generate(ProceduralKind::Humanoid, 1_500).unwrap();
    let dog = procedural::generate(ProceduralKind::Quadruped, 800).unwrap();
    let child = textured(procedural::generate(ProceduralKind::Child, 600).unwrap());
    let statue = static_character();
    let dog_baked = dog
        .clips
        .iter()
        .map(|c| placeholder_bake(&dog, c, 7))
        .collect();
    let dog_lod = lod::build_for_character(&dog, &LodOptions::default()).unwrap();
    vec![
        Input {
            lod: LodMesh::full_only(&human.mesh),
            baked: bake_all(&human, &opts),
            character: human,
        },
        Input {
            lod: dog_lod,
            baked: dog_baked,
            character: dog,
        },
        Input {
            lod: reversed_lod(&child),
            baked: bake_all(&child, &opts),
            character: child,
        },
        Input {
            lod: LodMesh::full_only(&statue.mesh),
            baked: bake_all(&statue, &opts),
            character: statue,
        },
    ]
}

fn build(inputs: &[Input]) -> CharacterPool {
    let entries: Vec<PoolEntry<'_>> = inputs
        .iter()
        .map(|i| PoolEntry {
            character: &i.character,
            lod: &i.lod,
            baked: &i.baked,
        })
        .collect();
    CharacterPool::build(&entries).unwrap()
}

#[test]
fn each_character_reads_back_as_it_went_in() {
    let inputs = inputs();
    let pool = build(&inputs);
    assert_eq!(pool.characters.len(), inputs.len());
    let (mut vertices, mut triangles, mut lod_entries, mut clips, mut materials, mut palettes) =
        (0u32, 0u32, 0u32, 0u32, 0u32, 0u32);
    for (i, input) in inputs.iter().enumerate() {
        let c = &input.character;
        let m = &c.mesh;
        let r = pool.characters[i];
        assert_eq!(pool.names[i], c.name);
        assert_eq!(pool.character_index(&c.name), Some(i));

        // Offsets are the running totals: the arrays hold the characters back to back.
        assert_eq!(
            (
                r.vertex_offset,
                r.triangle_offset,
                r.lod_offset,
                r.clip_offset,
                r.material_offset
            ),
            (vertices, triangles, lod_entries, clips, materials),
            "{}",
            c.name
        );
        assert_eq!(r.vertex_count as usize, m.vertex_count());
        assert_eq!(r.triangle_count as usize, input.lod.triangles.len());
        assert_eq!(r.joint_count as usize, c.skeleton.joint_count());
        assert_eq!(r.material_count as usize, c.materials.len());
        assert_eq!(r.flags, u32::from(m.flat_shaded));
        assert_eq!(r.height, c.height());
        let rest = Sphere {
            center: Vec3::from_slice(&r.rest_bounds[..3]),
            radius: r.rest_bounds[3],
        };
        assert!(
            m.positions.iter().all(|p| rest.contains(*p, 1e-5)),
            "{}",
            c.name
        );

        // Vertices in LOD order, every attribute.
        let vs = pool.vertices_of(i);
        assert_eq!(vs.len(), m.vertex_count());
        for (n, pv) in vs.iter().enumerate() {
            let s = input.lod.vertex_order[n] as usize;
            assert_eq!(pv.position, m.positions[s].to_array());
            assert_eq!(pv.normal, m.normals[s].to_array());
            assert_eq!(pv.uv, m.uvs[s].to_array());
            assert_eq!(pv.weights, m.weights[s]);
            for k in 0..4 {
                assert_eq!(pv.joint(k), m.joints[s][k] as u32);
            }
            assert_eq!(pv.material, r.material_offset + m.vertex_materials[s]);
            assert_eq!(pv.flags, u32::from(m.flat_shaded));
        }
        // Triangles and LOD tables.
        assert_eq!(pool.triangles_of(i), &input.lod.triangles[..]);
        assert_eq!(pool.collapse_of(i), &input.lod.collapse[..]);
        let (tc, err, up) = pool.lod_tables_of(i);
        assert_eq!(tc, &input.lod.tri_count[..]);
        assert_eq!(err, &input.lod.error[..]);
        assert_eq!(up, &input.lod.level_up[..]);
        // The triangles of the pool, mapped back through the vertex order, are the mesh's (the same
        // set for a LOD that sorted them).
        let mut back: Vec<[u32; 3]> = pool
            .triangles_of(i)
            .iter()
            .map(|t| t.map(|n| input.lod.vertex_order[n as usize]))
            .collect();
        let mut orig = m.triangles.clone();
        let canon = |t: &mut [u32; 3]| {
            let k = (0..3).min_by_key(|&k| t[k]).unwrap();
            t.rotate_left(k);
        };
        back.iter_mut().for_each(canon);
        orig.iter_mut().for_each(canon);
        back.sort_unstable();
        orig.sort_unstable();
        assert_eq!(back, orig, "{}", c.name);

        // Clips and palettes.
        let names: Vec<String> = if c.clips.is_empty() {
            vec![REST_CLIP_NAME.to_string()]
        } else {
            c.clips.iter().map(|k| k.name.clone()).collect()
        };
        assert_eq!(pool.clip_names[i], names);
        let recs = pool.clips_of(i);
        assert_eq!(recs.len(), input.baked.len());
        for (k, (rec, baked)) in recs.iter().zip(&input.baked).enumerate() {
            assert_eq!(rec.palette_offset, palettes, "{} clip {k}", c.name);
            assert_eq!(rec.frame_count, baked.frame_count);
            assert_eq!(rec.joint_count, baked.joint_count);
            assert_eq!(rec.rate_hz, baked.rate_hz);
            assert_eq!(rec.bake_error, baked.max_error);
            let b = baked.bounds;
            assert_eq!(rec.bounds, [b.center.x, b.center.y, b.center.z, b.radius]);
            if let Some(clip) = c.clips.get(k) {
                assert_eq!(rec.duration, clip.duration);
                assert_eq!(rec.flags, u32::from(clip.looping));
            }
            for f in 0..baked.frame_count {
                let got = pool.palette_frame(rec, f);
                let want = &baked.matrices
                    [(f * baked.joint_count) as usize..((f + 1) * baked.joint_count) as usize];
                assert_eq!(got.len(), want.len());
                for (g, w) in got.iter().zip(want) {
                    assert_eq!(*g, PaletteMatrix::from_mat4(w));
                    assert!(g.to_mat4().abs_diff_eq(*w, 1e-6));
                }
            }
            palettes += baked.frame_count * baked.joint_count;
        }

        // Materials.
        for (k, mat) in c.materials.iter().enumerate() {
            let rec = pool.materials[(r.material_offset as usize) + k];
            assert_eq!(rec.base_color, mat.base_color);
            assert_eq!(rec.double_sided, u32::from(mat.double_sided));
            match &mat.texture {
                Some(t) => {
                    assert_eq!(&pool.textures[rec.texture_layer as usize], t);
                    assert_eq!(
                        (rec.wrap_u, rec.wrap_v),
                        (wrap_code(t.wrap_u), wrap_code(t.wrap_v))
                    );
                }
                None => assert_eq!(rec.texture_layer, -1),
            }
        }

        vertices += r.vertex_count;
        triangles += r.triangle_count;
        lod_entries += r.vertex_count + 1;
        clips += r.clip_count;
        materials += r.material_count;
    }
    // Nothing else is in the arrays.
    assert_eq!(pool.vertices.len() as u32, vertices);
    assert_eq!(pool.collapse.len() as u32, vertices);
    assert_eq!(pool.triangles.len() as u32, triangles);
    assert_eq!(pool.tri_count.len() as u32, lod_entries);
    assert_eq!(pool.lod_error.len() as u32, lod_entries);
    assert_eq!(pool.level_up.len() as u32, lod_entries);
    assert_eq!(pool.clips.len() as u32, clips);
    assert_eq!(pool.materials.len() as u32, materials);
    assert_eq!(pool.palettes.len() as u32, palettes);
    assert_eq!(pool.textures.len(), 1);
    // The real LOD of the quadruped is a valid progressive mesh of a procedural character.
    inputs[1].lod.check_tables().unwrap();
}

#[test]
fn pool_arrays_upload_as_bytes() {
    let inputs = inputs();
    let pool = build(&inputs);
    let bytes: &[u8] = bytemuck::cast_slice(&pool.vertices);
    assert_eq!(bytes.len(), pool.vertices.len() * 64);
    let back: &[PoolVertex] = bytemuck::cast_slice(bytes);
    assert_eq!(back, &pool.vertices[..]);
    assert_eq!(
        bytemuck::cast_slice::<_, u8>(&pool.characters).len(),
        pool.characters.len() * 64
    );
    assert_eq!(
        bytemuck::cast_slice::<_, u8>(&pool.clips).len(),
        pool.clips.len() * 48
    );
    assert_eq!(
        bytemuck::cast_slice::<_, u8>(&pool.palettes).len(),
        pool.palettes.len() * 48
    );
    assert_eq!(
        bytemuck::cast_slice::<_, u8>(&pool.materials).len(),
        pool.materials.len() * 32
    );
    let tri: &[u32] = bytemuck::cast_slice(&pool.triangles);
    assert_eq!(tri.len(), pool.triangles.len() * 3);
}

#[test]
fn building_twice_gives_the_same_pool_and_order_matters() {
    let inputs = inputs();
    let a = build(&inputs);
    assert_eq!(a, build(&inputs));
    let rev: Vec<PoolEntry<'_>> = inputs
        .iter()
        .rev()
        .map(|i| PoolEntry {
            character: &i.character,
            lod: &i.lod,
            baked: &i.baked,
        })
        .collect();
    let b = CharacterPool::build(&rev).unwrap();
    let n = inputs.len();
    for i in 0..n {
        assert_eq!(
            a.vertices_of(i),
            b.vertices_of(n - 1 - i)
                .iter()
                .map(|v| PoolVertex {
                    material: v.material - b.characters[n - 1 - i].material_offset
                        + a.characters[i].material_offset,
                    ..*v
                })
                .collect::<Vec<_>>()
                .as_slice()
        );
        assert_eq!(a.triangles_of(i), b.triangles_of(n - 1 - i));
    }
}

#[test]
fn mismatched_entries_are_errors_naming_the_character() {
    let c = procedural::humanoid(600).unwrap();
    let lod = LodMesh::full_only(&c.mesh);
    let baked: Vec<BakedClip> = c.clips.iter().map(|k| placeholder_bake(&c, k, 3)).collect();
    fn entry<'a>(c: &'a Character, lod: &'a LodMesh, baked: &'a [BakedClip]) -> PoolEntry<'a> {
        PoolEntry {
            character: c,
            lod,
            baked,
        }
    }
    assert!(CharacterPool::build(&[entry(&c, &lod, &baked)]).is_ok());
    let build_one = |c, lod, baked| CharacterPool::build(&[entry(c, lod, baked)]).unwrap();

    let mut short = lod.clone();
    short.collapse.pop();
    let e = CharacterPool::build(&[entry(&c, &short, &baked)])
        .unwrap_err()
        .to_string();
    assert!(e.contains("humanoid") && e.contains("LOD"), "{e}");

    // A LOD whose error or level tables are short would make `lod_tables_of` read past them.
    for cut in [0, 1] {
        let mut short = lod.clone();
        if cut == 0 {
            short.error.pop();
        } else {
            short.level_up.pop();
        }
        let e = CharacterPool::build(&[entry(&c, &short, &baked)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("humanoid") && e.contains("LOD"), "{e}");
    }

    let e = CharacterPool::build(&[entry(&c, &lod, &baked[..2])])
        .unwrap_err()
        .to_string();
    assert!(e.contains("humanoid") && e.contains("bakes"), "{e}");

    let mut bad = baked.clone();
    bad[1].matrices.pop();
    let e = CharacterPool::build(&[entry(&c, &lod, &bad)])
        .unwrap_err()
        .to_string();
    assert!(e.contains("humanoid") && e.contains("walk"), "{e}");

    // Interval boxes: none (a bake made by hand) takes the clip's box for each interval; the
    // right count is kept; another count is an error naming the clip.
    let pool = build_one(&c, &lod, &baked);
    assert_eq!(pool.interval_boxes.len(), pool.clips.len() * 2);
    assert_eq!(pool.interval_boxes[1], pool.clip_boxes[0]);
    let mut boxed = baked.clone();
    for b in &mut boxed {
        b.interval_boxes = vec![[Vec3::splat(-1.0), Vec3::splat(1.0)]; 2];
    }
    let pool = build_one(&c, &lod, &boxed);
    assert_eq!(pool.interval_boxes[1], [-1.0, -1.0, -1.0, 1.0, 1.0, 1.0]);
    boxed[1].interval_boxes.pop();
    let e = CharacterPool::build(&[entry(&c, &lod, &boxed)])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("humanoid") && e.contains("walk") && e.contains("interval"),
        "{e}"
    );

    let mut other = baked.clone();
    other[0].joint_count -= 1;
    assert!(CharacterPool::build(&[entry(&c, &lod, &other)]).is_err());

    // Frame and joint counts whose product overflows 32 bits are an error, not an overflow.
    let mut huge = baked.clone();
    huge[0].frame_count = u32::MAX;
    huge[0].joint_count = c.skeleton.joint_count() as u32;
    assert!(CharacterPool::build(&[entry(&c, &lod, &huge)]).is_err());
}

#[test]
fn palette_matrix_round_trips_affine_matrices() {
    let m = Mat4::from_scale_rotation_translation(
        Vec3::new(1.5, 0.5, 2.0),
        Quat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0),
        Vec3::new(10.0, -3.0, 0.25),
    );
    let p = PaletteMatrix::from_mat4(&m);
    assert!(p.to_mat4().abs_diff_eq(m, 1e-6));
    // Row i dotted with (p, 1) is the i-th coordinate of the transformed point.
    let v = Vec3::new(0.3, -0.7, 1.9);
    let w = m.transform_point3(v);
    for i in 0..3 {
        let r = p.rows[i];
        let x = r[0] * v.x + r[1] * v.y + r[2] * v.z + r[3];
        assert!((x - w[i]).abs() < 1e-5);
    }
}

/// The layouts the WGSL structs mirror. Changing one of these is a change to every shader.
#[test]
fn gpu_record_layouts_are_pinned() {
    assert_eq!(size_of::<PoolVertex>(), 64);
    assert_eq!(offset_of!(PoolVertex, position), 0);
    assert_eq!(offset_of!(PoolVertex, material), 12);
    assert_eq!(offset_of!(PoolVertex, normal), 16);
    assert_eq!(offset_of!(PoolVertex, flags), 28);
    assert_eq!(offset_of!(PoolVertex, uv), 32);
    assert_eq!(offset_of!(PoolVertex, joints), 40);
    assert_eq!(offset_of!(PoolVertex, weights), 48);

    assert_eq!(size_of::<CharacterRecord>(), 64);
    assert_eq!(offset_of!(CharacterRecord, vertex_offset), 0);
    assert_eq!(offset_of!(CharacterRecord, vertex_count), 4);
    assert_eq!(offset_of!(CharacterRecord, triangle_offset), 8);
    assert_eq!(offset_of!(CharacterRecord, triangle_count), 12);
    assert_eq!(offset_of!(CharacterRecord, lod_offset), 16);
    assert_eq!(offset_of!(CharacterRecord, joint_count), 20);
    assert_eq!(offset_of!(CharacterRecord, clip_offset), 24);
    assert_eq!(offset_of!(CharacterRecord, clip_count), 28);
    assert_eq!(offset_of!(CharacterRecord, material_offset), 32);
    assert_eq!(offset_of!(CharacterRecord, material_count), 36);
    assert_eq!(offset_of!(CharacterRecord, flags), 40);
    assert_eq!(offset_of!(CharacterRecord, height), 44);
    assert_eq!(offset_of!(CharacterRecord, rest_bounds), 48);

    assert_eq!(size_of::<ClipRecord>(), 48);
    assert_eq!(offset_of!(ClipRecord, palette_offset), 0);
    assert_eq!(offset_of!(ClipRecord, frame_count), 4);
    assert_eq!(offset_of!(ClipRecord, joint_count), 8);
    assert_eq!(offset_of!(ClipRecord, flags), 12);
    assert_eq!(offset_of!(ClipRecord, rate_hz), 16);
    assert_eq!(offset_of!(ClipRecord, duration), 20);
    assert_eq!(offset_of!(ClipRecord, bake_error), 24);
    assert_eq!(offset_of!(ClipRecord, bounds), 32);

    assert_eq!(size_of::<PaletteMatrix>(), 48);
    assert_eq!(offset_of!(PaletteMatrix, rows), 0);

    assert_eq!(size_of::<MaterialRecord>(), 32);
    assert_eq!(offset_of!(MaterialRecord, base_color), 0);
    assert_eq!(offset_of!(MaterialRecord, texture_layer), 16);
    assert_eq!(offset_of!(MaterialRecord, wrap_u), 20);
    assert_eq!(offset_of!(MaterialRecord, wrap_v), 24);
    assert_eq!(offset_of!(MaterialRecord, double_sided), 28);

    assert_eq!(size_of::<InstanceRecord>(), 64);
    assert_eq!(offset_of!(InstanceRecord, position), 0);
    assert_eq!(offset_of!(InstanceRecord, heading), 12);
    assert_eq!(offset_of!(InstanceRecord, scale), 16);
    assert_eq!(offset_of!(InstanceRecord, character), 20);
    assert_eq!(offset_of!(InstanceRecord, clip), 24);
    assert_eq!(offset_of!(InstanceRecord, time_offset), 28);
    assert_eq!(offset_of!(InstanceRecord, speed), 32);
    assert_eq!(offset_of!(InstanceRecord, walk_speed), 36);
    assert_eq!(offset_of!(InstanceRecord, tint), 48);

    assert_eq!(size_of::<FrameVertex>(), 48);
    assert_eq!(offset_of!(FrameVertex, position), 0);
    assert_eq!(offset_of!(FrameVertex, slot), 12);
    assert_eq!(offset_of!(FrameVertex, normal), 16);
    assert_eq!(offset_of!(FrameVertex, material), 28);
    assert_eq!(offset_of!(FrameVertex, uv), 32);

    // Every record is a whole number of 16-byte rows, so arrays of them need no stride padding.
    for size in [
        size_of::<PoolVertex>(),
        size_of::<CharacterRecord>(),
        size_of::<ClipRecord>(),
        size_of::<PaletteMatrix>(),
        size_of::<MaterialRecord>(),
        size_of::<InstanceRecord>(),
        size_of::<FrameVertex>(),
    ] {
        assert_eq!(size % 16, 0);
    }
}
