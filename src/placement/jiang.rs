//! Placeholder: being written.

/// Why the Jiang et al. baseline failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JiangError {}
