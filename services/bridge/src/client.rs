//! A synchronous client of the station's API, for the command line and tests.

use std::time::Duration;

use apdl_api::v1;
use apdl_api::{Message, keys};

use crate::ZenohError;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

/// Why a session did not open or a request failed, as variants a caller decides on.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// Nothing accepts a TCP connection at any endpoint the session connects to.
    #[error("nothing listens there (is the router or the station running?)")]
    NothingListening { source: ZenohError },
    /// Something listens there but refused this session (its TLS, certificate or password).
    #[error("{endpoints} answers but refused this session: a wrong password, a certificate not from its CA, or no TLS; RUST_LOG=warn shows Zenoh's reason")]
    SessionRefused { endpoints: String, source: ZenohError },
    /// The session did not open for another reason (its configuration, say).
    #[error("opening the Zenoh session")]
    Open { source: ZenohError },
    /// The request could not be sent.
    #[error("{key}")]
    Request { key: String, source: ZenohError },
    /// No reply within the timeout: the station is not there, or may not be asked.
    #[error("{key}: no reply (is the station `{unit}` running and reachable? On a secured site only an operator may command it)")]
    NoReply { key: String, unit: String },
    /// The station answered with an error rather than a reply.
    #[error("{key}: {text}")]
    ErrorReply { key: String, text: String },
    #[error("{key}: malformed reply")]
    MalformedReply { key: String, source: apdl_api::DecodeError },
    /// The station did not answer `tune get` in time.
    #[error("the station did not answer within {within:?}")]
    NotReady { within: Duration, source: Box<ClientError> },
    /// It answered, but its controller did not start cycling in time.
    #[error("the station answered but its controller did not start cycling within {within:?} (no plant, or its drive did not enable)")]
    NotCycling { within: Duration },
}

/// The TCP endpoints `config` connects to that accept a connection now.
fn listening(config: &zenoh::Config) -> (usize, Vec<String>) {
    use std::net::ToSocketAddrs;
    let endpoints: Vec<String> = config.get_json("connect/endpoints").ok().and_then(|j| serde_json::from_str(&j).ok()).unwrap_or_default();
    let answering = endpoints
        .iter()
        .filter(|e| {
            let Some((_, address)) = e.split_once('/') else { return false };
            let address = address.split('#').next().unwrap_or(address);
            address
                .to_socket_addrs()
                .ok()
                .and_then(|mut a| a.next())
                .is_some_and(|a| std::net::TcpStream::connect_timeout(&a, Duration::from_secs(1)).is_ok())
        })
        .cloned()
        .collect();
    (endpoints.len(), answering)
}

#[derive(Debug)]
pub struct Client {
    session: zenoh::Session,
    unit: String,
    timeout: Duration,
    /// Who this client says it is, attached to every request (the station journals it).
    origin: Vec<u8>,
}

impl Client {
    /// Zenoh says only that it could not connect: a TCP probe of the endpoints tells a
    /// router or station that is not there from one that refused this session.
    pub fn open(config: zenoh::Config, unit: &str) -> Result<Self, ClientError> {
        let probe = config.clone();
        let user = config.get_json("transport/auth/usrpwd/user").ok().and_then(|j| serde_json::from_str::<String>(&j).ok()).unwrap_or_default();
        let session = zenoh::open(config).wait().map_err(|source| match listening(&probe) {
            (0, _) => ClientError::Open { source: ZenohError(source) },
            (_, answering) if answering.is_empty() => ClientError::NothingListening { source: ZenohError(source) },
            (_, answering) => ClientError::SessionRefused { endpoints: answering.join(", "), source: ZenohError(source) },
        })?;
        let origin = v1::Origin { user, session: session.zid().to_string() }.encode_to_vec();
        // Longer than the bridge's own answer (2 s, then `timed out`, within 2.2 s), so a
        // command's answer is the station's, never this client's guess.
        Ok(Self { session, unit: unit.to_owned(), timeout: Duration::from_secs(5), origin })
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

    /// [`Self::query`]; `urgent`: at Zenoh's highest priority (a get blocks rather than
    /// being dropped under congestion by default; `urgent` says so outright). Every get is
    /// express (a lone request waiting for its reply has nothing to batch with; a batch may
    /// wait for Zenoh's TX task up to `queue.batching.time_limit`), and its reply travels
    /// the same way.
    fn query_as(&self, key: &str, payload: Option<Vec<u8>>, urgent: bool) -> Result<Vec<u8>, ClientError> {
        let mut get = self.session.get(key).timeout(self.timeout).attachment(self.origin.clone()).express(true);
        if urgent {
            get = get.priority(Priority::RealTime).congestion_control(CongestionControl::Block);
        }
        if let Some(p) = payload {
            get = get.payload(p);
        }
        let replies = get.wait().map_err(|source| ClientError::Request { key: key.to_owned(), source: ZenohError(source) })?;
        match replies.recv() {
            Ok(reply) => match reply.into_result() {
                Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
                Err(e) => Err(ClientError::ErrorReply { key: key.to_owned(), text: String::from_utf8_lossy(&e.payload().to_bytes()).into_owned() }),
            },
            Err(_) => Err(ClientError::NoReply { key: key.to_owned(), unit: self.unit.clone() }),
        }
    }

    fn command(&self, key: String, payload: Vec<u8>) -> Result<v1::CommandReply, ClientError> {
        self.command_as(key, payload, false)
    }

    fn command_as(&self, key: String, payload: Vec<u8>, urgent: bool) -> Result<v1::CommandReply, ClientError> {
        let bytes = self.query_as(&key, Some(payload), urgent)?;
        v1::CommandReply::decode(bytes.as_slice()).map_err(|source| ClientError::MalformedReply { key, source })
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
        v1::Gains::decode(bytes.as_slice()).map_err(|source| ClientError::MalformedReply { key, source })
    }

    /// The station's journal: its newest `last` answered commands (0: all it keeps).
    pub fn journal(&self, last: u32) -> Result<v1::Journal, ClientError> {
        let key = keys::journal(&self.unit);
        let bytes = self.query(&key, Some(v1::JournalRequest { last }.encode_to_vec()))?;
        v1::Journal::decode(bytes.as_slice()).map_err(|source| ClientError::MalformedReply { key, source })
    }

    /// The AIS vessels as the station sees them, nearest first (`within_m` 0: all).
    pub fn ships(&self, within_m: f64) -> Result<v1::Ships, ClientError> {
        let key = keys::ships(&self.unit);
        let bytes = self.query(&key, Some(v1::ShipsRequest { within_m }.encode_to_vec()))?;
        v1::Ships::decode(bytes.as_slice()).map_err(|source| ClientError::MalformedReply { key, source })
    }

    /// Waits until the station can take a motion command, or `within` has passed: it
    /// answers `tune get` (its bridge is up, its controller has reported its gains), and its
    /// status says the controller cycles (the plant is there and its drive enabled; until
    /// then a setpoint is refused for want of a plant).
    pub fn wait_for_station(&self, within: Duration) -> Result<(), ClientError> {
        let now = std::time::Instant::now;
        let deadline = now() + within;
        let key = keys::status(&self.unit);
        let status = self.session.declare_subscriber(&key).wait().map_err(|source| ClientError::Request { key, source: ZenohError(source) })?;
        loop {
            match self.gains() {
                Ok(_) => break,
                Err(e) if now() >= deadline => return Err(ClientError::NotReady { within, source: Box::new(e) }),
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        }
        while now() < deadline {
            if let Ok(Some(s)) = status.recv_timeout(Duration::from_millis(100))
                && let Ok(s) = v1::Status::decode(s.payload().to_bytes().as_ref())
                && !s.stale
                && s.cycles > 0
            {
                return Ok(());
            }
        }
        Err(ClientError::NotCycling { within })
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
                Ok(r) => !r.accepted && matches!(r.refusal(), v1::Refusal::Busy | v1::Refusal::TimedOut),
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
        let key = keys::alive("*");
        let alive = self.session.liveliness().get(&key).timeout(within).wait().map_err(|source| ClientError::Request { key, source: ZenohError(source) })?;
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
        Self { session: self.session.clone(), unit: unit.to_owned(), timeout: self.timeout, origin: self.origin.clone() }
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
        let key = self.key;
        let Ok(reply) = self.replies.recv() else { return Err(ClientError::NoReply { key, unit: String::new() }) };
        let sample = match reply.into_result() {
            Ok(s) => s,
            Err(e) => return Err(ClientError::ErrorReply { key, text: String::from_utf8_lossy(&e.payload().to_bytes()).into_owned() }),
        };
        v1::CommandReply::decode(sample.payload().to_bytes().as_ref()).map_err(|source| ClientError::MalformedReply { key, source })
    }
}

impl Client {
    /// Sends a command and returns at once (for bursts).
    pub fn start(&self, key: String, payload: Vec<u8>) -> Result<PendingReply, ClientError> {
        let replies = match self.session.get(&key).payload(payload).attachment(self.origin.clone()).express(true).timeout(Duration::from_secs(10)).wait() {
            Ok(r) => r,
            Err(source) => return Err(ClientError::Request { key, source: ZenohError(source) }),
        };
        Ok(PendingReply { key, replies })
    }
}
