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
/// Must equal `CHAINS` in `shaders/fma_probe.wgsl`: FMAs per invocation per iteration.
pub const FMA_PROBE_CHAINS: u32 = 16;
/// Must equal `UNROLL` in `shaders/fma_probe.wgsl`: repeats of the chains per iteration.
pub const FMA_PROBE_UNROLL: u32 = 8;

/// Parses and validates WGSL with naga, as wgpu would, without a GPU.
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
        let ep = module.entry_points.iter().find(|e| e.name == "main").expect("entry point main");
        assert_eq!(ep.workgroup_size, [FMA_PROBE_WORKGROUP_SIZE, 1, 1]);
        assert!(FMA_PROBE_WGSL.contains(&format!("const CHAINS: u32 = {FMA_PROBE_CHAINS}u;")));
        assert!(FMA_PROBE_WGSL.contains(&format!("const UNROLL: u32 = {FMA_PROBE_UNROLL}u;")));
        assert_eq!(FMA_PROBE_WGSL.matches("= fma(").count() as u32, FMA_PROBE_CHAINS * FMA_PROBE_UNROLL);
    }
}
