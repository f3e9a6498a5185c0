fn main() {
    // SAFETY: the first statement of `main`: no other thread exists yet.
    unsafe { diaphane_renderer::gpu::headless_environment() };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "diaphane=info,diaphane_server=info,diaphane_renderer=info,wgpu=error".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    std::process::exit(diaphane::main());
}
