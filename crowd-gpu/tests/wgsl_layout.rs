//! Every WGSL struct has the size and field offsets of its `#[repr(C)]` Rust twin (DESIGN.md "Data
//! layout"), and every stage's WGSL parses and validates. naga reflects the WGSL layout; no GPU needed.

use crowd_core::frame::{FrameVertex, InstanceRecord, PlannedInstance};
use crowd_core::policy::Candidate;
use crowd_core::pool::{CharacterRecord, ClipRecord, MaterialRecord, PaletteMatrix, PoolVertex};
use crowd_core::shading::Lighting;
use crowd_gpu::layout::{CharSelect, ChunkParams, FrameUniform, LodEntry, ScanParams};
use crowd_gpu::shaders::{Stage, STRUCTS};
use std::mem::{offset_of, size_of};

fn parse(src: &str, what: &str) -> naga::Module {
    naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(src)))
}

/// The WGSL struct `name`'s size and its members' (name, offset).
fn wgsl_layout(module: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    for (handle, ty) in module.types.iter() {
        if ty.name.as_deref() != Some(name) {
            continue;
        }
        if let naga::TypeInner::Struct { members, span } = &ty.inner {
            assert_eq!(layouter[handle].size, *span);
            let m = members
                .iter()
                .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                .collect();
            return (*span, m);
        }
    }
    panic!("no WGSL struct {name}");
}

fn check(module: &naga::Module, name: &str, size: usize, fields: &[(&str, usize)]) {
    let (span, members) = wgsl_layout(module, name);
    assert_eq!(
        span as usize, size,
        "{name}: WGSL size {span}, Rust size {size}"
    );
    assert_eq!(
        members.len(),
        fields.len(),
        "{name}: WGSL members {members:?}, Rust fields {fields:?}"
    );
    for ((wname, woff), (rname, roff)) in members.iter().zip(fields) {
        assert_eq!(wname, rname, "{name}: member order");
        assert_eq!(
            *woff as usize, *roff,
            "{name}.{wname}: WGSL offset {woff}, Rust offset {roff}"
        );
    }
}

macro_rules! fields {
    ($t:ty: $($f:ident),* $(,)?) => {
        &[$((stringify!($f), offset_of!($t, $f))),*]
    };
}

#[test]
fn wgsl_structs_match_the_rust_records() {
    let m = parse(STRUCTS, "structs.wgsl");
    check(
        &m,
        "PoolVertex",
        size_of::<PoolVertex>(),
        fields!(PoolVertex: position, material, normal, flags, uv, joints, weights),
    );
    check(
        &m,
        "CharacterRecord",
        size_of::<CharacterRecord>(),
        fields!(CharacterRecord:
        vertex_offset, vertex_count, triangle_offset, triangle_count, lod_offset, joint_count,
        clip_offset, clip_count, material_offset, material_count, flags, height, rest_bounds),
    );
    check(
        &m,
        "ClipRecord",
        size_of::<ClipRecord>(),
        fields!(ClipRecord:
        palette_offset, frame_count, joint_count, flags, rate_hz, duration, bake_error, _pad, bounds),
    );
    // PaletteMatrix's `rows: [[f32; 4]; 3]` is three vec4 rows in WGSL
    let rows = offset_of!(PaletteMatrix, rows);
    check(
        &m,
        "PaletteMatrix",
        size_of::<PaletteMatrix>(),
        &[("row0", rows), ("row1", rows + 16), ("row2", rows + 32)],
    );
    check(
        &m,
        "MaterialRecord",
        size_of::<MaterialRecord>(),
        fields!(MaterialRecord: base_color, texture_layer, wrap_u, wrap_v, double_sided),
    );
    check(
        &m,
        "InstanceRecord",
        size_of::<InstanceRecord>(),
        fields!(InstanceRecord:
        position, heading, scale, character, clip, time_offset, speed, walk_speed, _pad, tint),
    );
    // FrameVertex's `_pad: [u32; 2]` is `flags, _pad` in WGSL (crowd_core::shading)
    let pad = offset_of!(FrameVertex, _pad);
    check(
        &m,
        "FrameVertex",
        size_of::<FrameVertex>(),
        &[
            ("position", offset_of!(FrameVertex, position)),
            ("slot", offset_of!(FrameVertex, slot)),
            ("normal", offset_of!(FrameVertex, normal)),
            ("material", offset_of!(FrameVertex, material)),
            ("uv", offset_of!(FrameVertex, uv)),
            ("flags", pad),
            ("_pad", pad + 4),
        ],
    );
    check(
        &m,
        "PlannedInstance",
        size_of::<PlannedInstance>(),
        fields!(PlannedInstance: id, n, t, vertex_offset, index_offset),
    );
    check(
        &m,
        "Lighting",
        size_of::<Lighting>(),
        fields!(Lighting:
        sun_direction, sun_color, ambient, clear_color, ground_color_a, ground_color_b),
    );
    check(
        &m,
        "Candidate",
        size_of::<Candidate>(),
        fields!(Candidate: id, character, distance, radius, scale),
    );
    check(
        &m,
        "ChunkParams",
        size_of::<ChunkParams>(),
        fields!(ChunkParams: base, len, _pad0, _pad1),
    );
    check(
        &m,
        "LodEntry",
        size_of::<LodEntry>(),
        fields!(LodEntry: tri_count, level_up, error, _pad),
    );
    check(
        &m,
        "CharSelect",
        size_of::<CharSelect>(),
        fields!(CharSelect:
        lod_offset, vertex_count, triangle_count, min_level, tri_factor, _pad0, _pad1, _pad2),
    );
    check(
        &m,
        "FrameUniform",
        size_of::<FrameUniform>(),
        fields!(FrameUniform:
        view_proj, planes, eye, lighting, time, instance_count, policy, skin_method, budget,
        param_a, param_b, projection_scale, max_vertices, max_indices, max_planned, near,
        debug_lod, vertex_chunk, triangle_chunk, exact_raster, viewport, _pad0, _pad1),
    );
}

#[test]
fn scan_params_match() {
    let m = parse(&Stage::Scan.source(), "scan.wgsl");
    check(
        &m,
        "ScanParams",
        size_of::<ScanParams>(),
        fields!(ScanParams:
        level, levels, count_word, total_word, args_word, mode, _pad0, _pad1, offsets),
    );
}

#[test]
fn every_stage_validates() {
    let mut errors = Vec::new();
    for stage in Stage::ALL {
        let src = stage.source();
        let module = match naga::front::wgsl::parse_str(&src) {
            Ok(m) => m,
            Err(e) => {
                errors.push(format!("{}: {}", stage.file(), e.emit_to_string(&src)));
                continue;
            }
        };
        if let Err(e) = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        {
            errors.push(format!("{}: {}", stage.file(), e.emit_to_string(&src)));
        }
    }
    // the draw with the exact-barycentrics entry points
    let src = crowd_gpu::shaders::draw_source(true);
    match naga::front::wgsl::parse_str(&src) {
        Ok(module) => {
            if let Err(e) = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::PRIMITIVE_INDEX,
            )
            .validate(&module)
            {
                errors.push(format!("draw_exact.wgsl: {}", e.emit_to_string(&src)));
            }
        }
        Err(e) => errors.push(format!("draw_exact.wgsl: {}", e.emit_to_string(&src))),
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn state_words_match() {
    use crowd_gpu::layout::words::*;
    let m = parse(STRUCTS, "structs.wgsl");
    let constant = |name: &str| -> u32 {
        let (_, c) = m
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no WGSL constant {name}"));
        match m.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(v)) => v,
            ref e => panic!("{name}: {e:?}"),
        }
    };
    for (name, v) in [
        ("T_VISIBLE", T_VISIBLE),
        ("T_PLAN", T_PLAN),
        ("T_SUM", T_SUM),
        ("S_DRAWN_PLANNED", S_DRAWN_PLANNED),
        ("S_DRAWN_VERTICES", S_DRAWN_VERTICES),
        ("S_DRAWN_INDICES", S_DRAWN_INDICES),
        ("S_OVERFLOW", S_OVERFLOW),
        ("S_INSTANCES", S_INSTANCES),
        ("B_PHASE", B_PHASE),
        ("B_LO", B_LO),
        ("B_HI", B_HI),
        ("B_PROBE", B_PROBE),
        ("B_RESULT", B_RESULT),
        ("B_COUNT", B_COUNT),
        ("A_VISIBLE", A_VISIBLE),
        ("A_TRIANGLE_CHUNKS", A_TRIANGLE_CHUNKS),
        ("A_VERTEX_CHUNKS", A_VERTEX_CHUNKS),
        ("MAX_CHUNKS", MAX_CHUNKS),
        ("A_EVAL", A_EVAL),
        ("A_DRAW", A_DRAW),
        ("S_STATS", S_STATS),
        ("A_SCAN", A_SCAN),
        ("MAX_SCAN_LEVELS", MAX_SCAN_LEVELS),
        ("SCAN_SLOTS", SCAN_SLOTS),
        ("STATE_WORDS", STATE_WORDS),
        ("ARGS_WORDS", ARGS_WORDS),
    ] {
        assert_eq!(constant(name), v, "{name}");
    }
}
