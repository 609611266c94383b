//! The WGSL sources, embedded from `shaders/`, and the constants they share with Rust.

/// `shaders/smoke.wgsl`.
pub const SMOKE_WGSL: &str = include_str!("../../shaders/smoke.wgsl");
/// Must equal `WORKGROUP_SIZE` in `shaders/smoke.wgsl` (a test checks it against naga).
pub const SMOKE_WORKGROUP_SIZE: u32 = 64;

/// `shaders/ensemble.wgsl`.
pub const ENSEMBLE_WGSL: &str = include_str!("../../shaders/ensemble.wgsl");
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
mod tests {
    use super::*;

    #[test]
    fn smoke_shader_validates_and_workgroup_size_matches() {
        let (module, _) = validate_wgsl(SMOKE_WGSL).expect("smoke.wgsl is valid");
        let ep = module.entry_points.iter().find(|e| e.name == "main").expect("entry point main");
        assert_eq!(ep.workgroup_size, [SMOKE_WORKGROUP_SIZE, 1, 1]);
    }

    #[test]
    fn fma_probe_validates_and_its_constants_match() {
        let (module, _) = validate_wgsl(FMA_PROBE_WGSL).expect("fma_probe.wgsl is valid");
        assert!(FMA_PROBE_WGSL.contains(&format!("const UNROLL: u32 = {FMA_PROBE_UNROLL}u;")));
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
