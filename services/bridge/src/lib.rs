//! The Zenoh bridge: the station's remote face. Queryables take setpoints, gains and modes,
//! check them and forward them to the controller over shared memory; telemetry and status
//! go out as protobuf. Nothing here can delay the hard loop: the bridge only reads the
//! controller's telemetry and writes commands that the controller takes between cycles.

mod arrival;
pub mod checks;
pub mod client;
pub mod config;
pub mod follow;
pub mod journal;
pub mod run;
mod site;

pub use config::BridgeConfig;
pub use run::run;

/// A Zenoh error that displays as [`zenoh_message`]: the cause kept in typed errors.
#[derive(Debug)]
pub struct ZenohError(pub zenoh::Error);

impl std::fmt::Display for ZenohError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&zenoh_message(&self.0))
    }
}

impl std::error::Error for ZenohError {}

/// An error with its causes, `outer: cause: cause`, for a reply's text.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// A Zenoh error as a person reads it: without the source locations Zenoh puts in it
/// (`... at /root/.cargo/registry/.../tcp.rs:61.`), wherever they stand.
pub fn zenoh_message(e: &dyn std::fmt::Display) -> String {
    let mut text = e.to_string();
    let mut from = 0;
    while let Some(i) = text[from..].find(" at /").map(|i| i + from) {
        let rest = &text[i + 5..];
        let Some(rs) = rest.find(".rs:").filter(|&r| !rest[..r].contains(' ')) else {
            from = i + 5;
            continue;
        };
        let digits = rest[rs + 4..].bytes().take_while(u8::is_ascii_digit).count();
        let mut end = i + 5 + rs + 4 + digits;
        if text[end..].starts_with('.') {
            end += 1;
        }
        text.replace_range(i..end, "");
        from = i;
    }
    text.trim_end_matches('.').to_owned()
}

#[cfg(test)]
mod tests {
    #[test]
    fn source_locations_are_removed_wherever_they_stand() {
        let zenoh = "Can not bind: [127.0.0.1:7447: Address in use (os error 98) at /root/.cargo/x/tcp.rs:61.]: again at /root/y/unicast.rs:338.";
        assert_eq!(super::zenoh_message(&zenoh), "Can not bind: [127.0.0.1:7447: Address in use (os error 98)]: again");
        assert_eq!(super::zenoh_message(&"looked at /etc/hosts"), "looked at /etc/hosts");
    }
}
