//! The WGSL sources, embedded from `shaders/`, and the constants they share with Rust.

/// `shaders/smoke.wgsl`.
pub const SMOKE_WGSL: &str = include_str!("../../shaders/smoke.wgsl");
/// Must equal `WORKGROUP_SIZE` in `shaders/smoke.wgsl` (a test checks it against naga).
pub const SMOKE_WORKGROUP_SIZE: u32 = 64;

/// The ensemble kernel, one WGSL module from five files, each beside its Rust twin:
/// `ensemble.wgsl` (the entry point and bindings: src/gpu/ensemble.rs and
/// src/gpu/layout.rs), `instance.wgsl` (the instance state: src/gpu/layout.rs), `model.wgsl` (the equations of motion: src/model/rhs.rs), `rk4.wgsl`
/// (the step: src/reference/rk4.rs) and `reduce.wgsl` (the reduction: src/analysis/mod.rs).
/// WGSL declarations may come in any order, so the files are simply joined.
pub const ENSEMBLE_WGSL: &str = concat!(
    include_str!("../../shaders/ensemble.wgsl"),
    include_str!("../../shaders/instance.wgsl"),
    include_str!("../../shaders/model.wgsl"),
    include_str!("../../shaders/rk4.wgsl"),
    include_str!("../../shaders/reduce.wgsl"),
);

/// The packing kernel of run-until-settled (`resume.wgsl`: src/gpu/resume.rs) with the
/// instance state it packs (`instance.wgsl`).
pub const RESUME_WGSL: &str =
    concat!(include_str!("../../shaders/resume.wgsl"), include_str!("../../shaders/instance.wgsl"));
/// Must equal `WORKGROUP_SIZE` in `shaders/resume.wgsl` (a test checks it against naga).
pub const RESUME_WORKGROUP_SIZE: u32 = 64;

/// Every copy of the physics and the reduction: each shader file and every Rust file that
/// does what it does (the f64/f32 scalar mirror, the exact vector lanes, the fused lanes, the
/// host side and its `Gpu*` layouts). Each listed file's header names its shader, and a
/// test checks both; `docs/layout.md` draws the same map.
pub const SHADER_TWINS: [(&str, &[&str]); 8] = [
    (
        "shaders/ensemble.wgsl",
        &["src/gpu/ensemble.rs", "src/gpu/layout.rs", "src/reference/rk4.rs", "src/engine/lanes/march.rs"],
    ),
    ("shaders/instance.wgsl", &["src/gpu/layout.rs"]),
    ("shaders/resume.wgsl", &["src/gpu/resume.rs"]),
    ("shaders/model.wgsl", &["src/model/rhs.rs", "src/engine/lanes/model.rs", "src/engine/lanes/fused.rs"]),
    ("shaders/rk4.wgsl", &["src/reference/rk4.rs", "src/engine/lanes/rk4.rs", "src/engine/lanes/fused.rs"]),
    ("shaders/reduce.wgsl", &["src/analysis/mod.rs", "src/engine/lanes/reduce.rs"]),
    ("shaders/smoke.wgsl", &["src/gpu/smoke.rs"]),
    ("shaders/fma_probe.wgsl", &["src/studies/bench/probe.rs"]),
];
/// The default of the override `WORKGROUP_SIZE` in `shaders/ensemble.wgsl` (checked
/// against naga); `WINGSWEEP_WORKGROUP_SIZE` or `EnsembleEngine::with_workgroup_size`
/// choose another per adapter.
pub const ENSEMBLE_WORKGROUP_SIZE: u32 = 64;
/// The workgroup sizes `bench` measures.
pub const ENSEMBLE_WORKGROUP_CANDIDATES: [u32; 5] = [32, 64, 128, 256, 512];

/// `shaders/fma_probe.wgsl`.
pub const FMA_PROBE_WGSL: &str = include_str!("../../shaders/fma_probe.wgsl");
/// Must equal `WORKGROUP_SIZE` in `shaders/fma_probe.wgsl`.
pub const FMA_PROBE_WORKGROUP_SIZE: u32 = 64;
/// The entry points of `shaders/fma_probe.wgsl` and the independent FMA chains each
/// invocation of it carries (as vec4 accumulators, four chains each).
pub const FMA_PROBE_ENTRY_POINTS: [(&str, u32); 3] = [("chains8", 8), ("chains12", 12), ("chains16", 16)];
/// Must equal `UNROLL` in `shaders/fma_probe.wgsl`: FMAs per chain per iteration.
pub const FMA_PROBE_UNROLL: u32 = 8;

/// A `const` of type u32 in a parsed module, by name (tests read the shader's constants from
/// naga's module, not from its text).
#[cfg(test)]
pub fn module_u32(module: &naga::Module, name: &str) -> Option<u32> {
    let (_, c) = module.constants.iter().find(|(_, c)| c.name.as_deref() == Some(name))?;
    match module.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::U32(v)) => Some(v),
        _ => None,
    }
}

/// Parses and validates WGSL with naga, as wgpu would, without a GPU.
#[cfg(test)]
pub fn validate_wgsl(source: &str) -> Result<(naga::Module, naga::valid::ModuleInfo), String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| e.emit_to_string(source))?;
    let info = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map_err(|e| e.emit_to_string(source))?;
    Ok((module, info))
}

#[cfg(test)]
#[allow(clippy::cast_possible_truncation)]
mod tests {
    /// A file's module header: its leading `//!` lines.
    fn header(path: &std::path::Path) -> String {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        text.lines().take_while(|l| l.starts_with("//!")).collect::<Vec<_>>().join("\n")
    }

    #[test]
    fn every_shader_file_sits_beside_its_rust_twins_and_the_ensemble_joins_its_parts() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        for (wgsl, twins) in SHADER_TWINS {
            assert!(root.join(wgsl).is_file(), "{wgsl} is on the twins map but not in shaders/");
            assert!(!twins.is_empty(), "{wgsl} has no Rust twin");
            for twin in twins {
                assert!(root.join(twin).is_file(), "{twin} (a twin of {wgsl}) does not exist");
                let head = header(&root.join(twin));
                assert!(head.contains(&format!("`{wgsl}`")), "{twin}'s header does not name its shader `{wgsl}`");
            }
        }
        let files: Vec<_> = std::fs::read_dir(root.join("shaders")).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(files.len(), SHADER_TWINS.len(), "a shader without a twin in SHADER_TWINS: {files:?}");
        // The map in docs/layout.md lists every pair.
        let layout = std::fs::read_to_string(root.join("docs/layout.md")).unwrap();
        for (wgsl, twins) in SHADER_TWINS {
            let row = layout.lines().find(|l| l.starts_with(&format!("| `{wgsl}`"))).unwrap_or_default();
            for twin in twins {
                assert!(row.contains(&format!("`{twin}`")), "docs/layout.md's twins map lacks {twin} for {wgsl}");
            }
        }
        // Every part's functions are in the joined module.
        let (module, _) = validate_wgsl(ENSEMBLE_WGSL).expect("the joined ensemble module is valid");
        for f in ["acceleration", "kink_split_step", "record_segment", "envelope_pushed"] {
            assert!(module.functions.iter().any(|(_, g)| g.name.as_deref() == Some(f)), "{f}");
        }
        assert!(module.entry_points.iter().any(|e| e.name == "main"));
    }

    use super::*;

    #[test]
    fn smoke_shader_validates_and_workgroup_size_matches() {
        let (module, _) = validate_wgsl(SMOKE_WGSL).expect("smoke.wgsl is valid");
        let ep = module.entry_points.iter().find(|e| e.name == "main").expect("entry point main");
        assert_eq!(ep.workgroup_size, [SMOKE_WORKGROUP_SIZE, 1, 1]);
    }

    #[test]
    fn resume_shader_validates_and_packs_with_the_ensembles_instance() {
        let (module, _) = validate_wgsl(RESUME_WGSL).expect("the resume module is valid");
        assert_eq!(module_u32(&module, "WORKGROUP_SIZE"), Some(RESUME_WORKGROUP_SIZE));
        let ep = module.entry_points.iter().find(|e| e.name == "main").expect("entry point main");
        assert_eq!(ep.workgroup_size, [RESUME_WORKGROUP_SIZE, 1, 1]);
        assert!(module.functions.iter().any(|(_, f)| f.name.as_deref() == Some("fresh_instance")));
        // The same `Instance` as the ensemble kernel's, member by member.
        let (ensemble, _) = validate_wgsl(ENSEMBLE_WGSL).expect("the ensemble module is valid");
        let layout = |m: &naga::Module| {
            m.types.iter().find(|(_, t)| t.name.as_deref() == Some("Instance")).map(|(_, t)| t.inner.clone())
        };
        assert!(layout(&module).is_some());
        let names = |m: &naga::Module| match layout(m) {
            Some(naga::TypeInner::Struct { members, span }) => {
                (span, members.iter().map(|x| (x.name.clone(), x.offset)).collect::<Vec<_>>())
            }
            _ => panic!("Instance is not a struct"),
        };
        assert_eq!(names(&module), names(&ensemble));
    }

    #[test]
    fn fma_probe_validates_and_its_constants_match() {
        let (module, _) = validate_wgsl(FMA_PROBE_WGSL).expect("fma_probe.wgsl is valid");
        assert_eq!(module_u32(&module, "UNROLL"), Some(FMA_PROBE_UNROLL));
        assert_eq!(module.entry_points.len(), FMA_PROBE_ENTRY_POINTS.len());
        for (name, chains) in FMA_PROBE_ENTRY_POINTS {
            let ep =
                module.entry_points.iter().find(|e| e.name == name).unwrap_or_else(|| panic!("entry point {name}"));
            assert_eq!(ep.workgroup_size, [FMA_PROBE_WORKGROUP_SIZE, 1, 1], "{name}");
            // The FLOP count assumes UNROLL rounds of one vec4 FMA per four chains in the loop.
            let body =
                FMA_PROBE_WGSL.split(&format!("fn {name}(")).nth(1).expect("its source").split("\n}\n").next().unwrap();
            assert_eq!(body.matches("= f(a").count() as u32, chains / 4 * FMA_PROBE_UNROLL, "{name}");
            assert_eq!(body.matches("var a").count() as u32, chains / 4, "{name}");
        }
    }
}
