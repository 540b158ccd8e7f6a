pub mod ais;
pub mod bounds;
pub mod docs;
pub mod drive;
pub mod examples;
pub mod simulate;
