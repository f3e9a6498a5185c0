use diaphane_renderer::RenderError;

#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error("recipe: {0}")]
    Recipe(String),
    #[error("study package: {0}")]
    Package(String),
    #[error(transparent)]
    Render(#[from] RenderError),
    /// Scenes that could not be made fair; nothing was written.
    #[error("{} scene(s) could not be made fair (nothing was written; relax the fairness settings, choose other views, or pass --skip-unfair):\n{}", .0.len(), .0.iter().map(|r| format!("  {}: {}", r.scene, r.reason)).collect::<Vec<_>>().join("\n"))]
    Unfair(Vec<crate::package::Rejection>),
}

pub type Result<T> = std::result::Result<T, GenerateError>;
