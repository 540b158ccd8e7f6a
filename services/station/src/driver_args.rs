//! `--driver` and `--interface`: what moves the mechanism, for `apdl up` and `apdl plant`.

use apdl_core::station::StationConfig;

#[derive(Debug, Clone, clap::Args)]
pub struct DriverArgs {
    /// What moves the mechanism: the simulator, or servo drives on EtherCAT (their
    /// identities from a scan of `--interface`; direction and zero are the station file's).
    #[arg(long, value_enum, default_value = "simulator", conflicts_with = "config")]
    pub driver: Driver,
    /// The EtherCAT segment's network interface (with `--driver ethercat`).
    #[arg(long, required_if_eq("driver", "ethercat"), conflicts_with = "config")]
    pub interface: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Driver {
    Simulator,
    Ethercat,
}

impl DriverArgs {
    /// With `--driver ethercat`: the station's `[drive]` from a scan of the segment, and
    /// the delay the bus adds declared (the torque written in cycle k acts in cycle k+1).
    pub fn apply(&self, s: &mut StationConfig) -> anyhow::Result<()> {
        if let (Driver::Ethercat, Some(interface)) = (self.driver, &self.interface) {
            let bus = apdl_ethercat::Bus::open(interface, std::time::Duration::from_millis(30))?;
            s.drive = apdl_ethercat::drive_section(interface, &apdl_ethercat::scan(&bus)?)?;
            s.actuator.delay_periods = s.actuator.delay_periods.max(1);
        }
        Ok(())
    }
}
