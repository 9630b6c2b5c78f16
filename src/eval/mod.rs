//! Quality measures.

mod ari;

pub use ari::adjusted_rand_index;
