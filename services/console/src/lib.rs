//! The operator's console: commands to a station over Zenoh (`apdl target`, `tune`,
//! `mode`, `status`, `watch`, `journal`), recordings (`record`, `plot`) and the Foxglove
//! view. A client of the bridge only; nothing here runs on the station.

pub mod recording;
pub mod remote;
pub mod ships;
pub mod tune_search;
pub mod view;
