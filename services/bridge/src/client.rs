//! A synchronous client of the station's API, for the command line and tests.

use std::time::Duration;

use apdl_api::v1;
use apdl_api::{Message, keys};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

/// A request failed: no station, no reply, or a reply that does not decode.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ClientError(pub String);

#[derive(Debug)]
pub struct Client {
    session: zenoh::Session,
    unit: String,
    timeout: Duration,
}

impl Client {
    pub fn open(config: zenoh::Config, unit: &str) -> Result<Self, ClientError> {
        let session = zenoh::open(config).wait().map_err(|e| ClientError(format!("opening the Zenoh session: {e}")))?;
        Ok(Self { session, unit: unit.to_owned(), timeout: Duration::from_secs(3) })
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    pub fn unit(&self) -> &str {
        &self.unit
    }

    /// One get on `key` with an optional payload; the first reply's bytes.
    pub fn query(&self, key: &str, payload: Option<Vec<u8>>) -> Result<Vec<u8>, ClientError> {
        self.query_as(key, payload, false)
    }

    /// [`Self::query`]; `urgent`: at Zenoh's highest priority, not batched, and blocking
    /// rather than dropped under congestion (its reply travels the same way).
    fn query_as(&self, key: &str, payload: Option<Vec<u8>>, urgent: bool) -> Result<Vec<u8>, ClientError> {
        let mut get = self.session.get(key).timeout(self.timeout);
        if urgent {
            get = get.priority(Priority::RealTime).express(true).congestion_control(CongestionControl::Block);
        }
        if let Some(p) = payload {
            get = get.payload(p);
        }
        let replies = get.wait().map_err(|e| ClientError(format!("{key}: {e}")))?;
        match replies.recv() {
            Ok(reply) => match reply.into_result() {
                Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                Err(e) => Err(ClientError(format!("{key}: {}", String::from_utf8_lossy(&e.payload().to_bytes())))),
            },
            Err(_) => Err(ClientError(format!("{key}: no reply (is the station `{}` running and reachable? On a secured site only an operator may command it)", self.unit))),
        }
    }

    fn command(&self, key: String, payload: Vec<u8>) -> Result<v1::CommandReply, ClientError> {
        self.command_as(key, payload, false)
    }

    fn command_as(&self, key: String, payload: Vec<u8>, urgent: bool) -> Result<v1::CommandReply, ClientError> {
        let bytes = self.query_as(&key, Some(payload), urgent)?;
        v1::CommandReply::decode(bytes.as_slice()).map_err(|e| ClientError(format!("{key}: malformed reply: {e}")))
    }

    pub fn setpoint(&self, sp: &v1::Setpoint) -> Result<v1::CommandReply, ClientError> {
        self.command(keys::setpoint(&self.unit), sp.encode_to_vec())
    }

    pub fn set_gains(&self, g: &v1::Gains) -> Result<v1::CommandReply, ClientError> {
        self.command(keys::gains(&self.unit), g.encode_to_vec())
    }

    pub fn gains(&self) -> Result<v1::Gains, ClientError> {
        let key = keys::gains(&self.unit);
        let bytes = self.query(&key, None)?;
        v1::Gains::decode(bytes.as_slice()).map_err(|e| ClientError(format!("{key}: malformed reply: {e}")))
    }

    /// Waits until the station answers `tune get` (its bridge is up and its controller has
    /// reported its gains), or `within` has passed.
    pub fn wait_for_station(&self, within: Duration) -> Result<(), ClientError> {
        let deadline = std::time::Instant::now() + within;
        loop {
            match self.gains() {
                Ok(_) => return Ok(()),
                Err(e) if std::time::Instant::now() >= deadline => return Err(ClientError(format!("the station did not answer within {within:?}: {e}"))),
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        }
    }

    /// A mode request, urgent (see [`Self::query_as`]).
    pub fn mode(&self, mode: v1::Mode) -> Result<v1::CommandReply, ClientError> {
        self.command_as(keys::mode(&self.unit), v1::ModeRequest { mode: mode as i32 }.encode_to_vec(), true)
    }

    /// ESTOP, sent again until the station's own acknowledgement or a refusal that is not
    /// a lost or unanswered request, or until `within` has passed. An ESTOP is idempotent,
    /// and one the station answered `timed out` expired unapplied, so sending it again
    /// never stops the station twice. Returns the last answer and the attempts made.
    pub fn estop(&self, within: Duration) -> (Result<v1::CommandReply, ClientError>, u32) {
        let until = std::time::Instant::now() + within;
        let mut attempts = 0;
        let mut pause = Duration::from_millis(100);
        loop {
            attempts += 1;
            let answer = self.mode(v1::Mode::Estop);
            let again = match &answer {
                Ok(r) => !r.accepted && (r.busy || r.error.starts_with("timed out")),
                Err(_) => true,
            };
            if !again || std::time::Instant::now() >= until {
                return (answer, attempts);
            }
            std::thread::sleep(pause.min(until.saturating_duration_since(std::time::Instant::now())));
            pause = (pause * 2).min(Duration::from_secs(1));
        }
    }

    /// The units of every live station (their bridges' liveliness tokens).
    pub fn live_units(&self, within: Duration) -> Result<Vec<String>, ClientError> {
        let alive = self.session.liveliness().get(keys::alive("*")).timeout(within).wait().map_err(|e| ClientError(format!("liveliness: {e}")))?;
        let mut units: Vec<String> = Vec::new();
        while let Ok(reply) = alive.recv() {
            if let Ok(sample) = reply.result()
                && let Some(u) = keys::unit_of(sample.key_expr().as_str())
            {
                units.push(u.to_owned());
            }
        }
        units.sort();
        units.dedup();
        Ok(units)
    }

    /// The same session for another station.
    pub fn for_unit(&self, unit: &str) -> Self {
        Self { session: self.session.clone(), unit: unit.to_owned(), timeout: self.timeout }
    }

    /// Raw bytes to a command key (for tests of malformed input).
    pub fn raw_command(&self, key: String, payload: Vec<u8>) -> Result<v1::CommandReply, ClientError> {
        self.command(key, payload)
    }
}

/// A command sent without waiting; [`PendingReply::wait`] takes its answer.
#[derive(Debug)]
pub struct PendingReply {
    key: String,
    replies: zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>,
}

impl PendingReply {
    pub fn wait(self) -> Result<v1::CommandReply, ClientError> {
        let reply = self.replies.recv().map_err(|_| ClientError(format!("{}: no reply", self.key)))?;
        let sample = reply.into_result().map_err(|e| ClientError(format!("{}: {}", self.key, String::from_utf8_lossy(&e.payload().to_bytes()))))?;
        v1::CommandReply::decode(sample.payload().to_bytes().as_ref()).map_err(|e| ClientError(format!("{}: malformed reply: {e}", self.key)))
    }
}

impl Client {
    /// Sends a command and returns at once (for bursts).
    pub fn start(&self, key: String, payload: Vec<u8>) -> Result<PendingReply, ClientError> {
        let replies = self.session.get(&key).payload(payload).timeout(Duration::from_secs(10)).wait().map_err(|e| ClientError(format!("{key}: {e}")))?;
        Ok(PendingReply { key, replies })
    }
}
