//! The adapter is found and has what the pipeline needs.

#[test]
fn adapter_is_found_and_described() {
    let Some(ctx) = crowd_gpu::device::test_context("adapter_is_found_and_described") else {
        return;
    };
    eprintln!("adapter: {}", ctx.describe());
    assert!(!ctx.info.name.is_empty());
    crowd_gpu::device::check_device(&ctx.device).unwrap();
}

#[test]
fn print_adapter_features() {
    let Some(ctx) = crowd_gpu::device::test_context("print_adapter_features") else {
        return;
    };
    eprintln!("features: {:?}", ctx.adapter.features());
    eprintln!("limits: {:?}", ctx.adapter.limits());
}
