//! Who may do what on a site: Zenoh's own access control, default deny, written for the
//! router. The router checks every message on each session's face, in both directions,
//! so each rule names the flow from the router's side: `ingress` is what a session sends,
//! `egress` what the router passes on to it.

use apdl_api::keys;
use serde_json::{Value, json};

/// A user's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Commands every station (setpoints, gains, modes) and watches everything.
    Operator,
    /// Watches telemetry and status, and sees which stations are alive; commands nothing.
    Observer,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Operator => "operator",
            Role::Observer => "observer",
        }
    }
}

/// The identity the site's AIS node connects with (`apdl site add-ais`).
pub const AIS_IDENTITY: &str = "ais-node";

/// The identity a station's bridge connects with: its username and its certificate's name.
pub fn station_identity(unit: &str) -> String {
    format!("station-{unit}")
}

fn rule(id: &str, flow: &str, messages: &[&str], key_exprs: &[String]) -> Value {
    json!({ "id": id, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": key_exprs })
}

/// Rules for one station: it alone publishes its telemetry and status, serves its
/// commands and holds its liveliness token; it is asked only its own commands.
fn station_rules(unit: &str) -> Vec<Value> {
    let id = station_identity(unit);
    let served = [keys::commands(unit), keys::journal(unit), keys::ships(unit)];
    let vessels = [keys::vessel("*")];
    vec![
        rule(&format!("{id}-hears-ships"), "ingress", &["declare_subscriber", "query"], &vessels),
        rule(&format!("{id}-is-told-ships"), "egress", &["put", "delete", "reply", "declare_queryable"], &vessels),
        rule(&format!("{id}-publishes"), "ingress", &["put"], &[keys::telemetry(unit), keys::status(unit)]),
        rule(&format!("{id}-serves"), "ingress", &["declare_queryable", "reply"], &served),
        rule(&format!("{id}-is-alive"), "ingress", &["liveliness_token"], &[keys::alive(unit)]),
        // The router's word when another session holds this identity (only it publishes there).
        rule(&format!("{id}-hears-its-holders"), "ingress", &["declare_subscriber"], &[keys::identity(unit)]),
        rule(&format!("{id}-is-told-its-holders"), "egress", &["put"], &[keys::identity(unit)]),
        rule(&format!("{id}-is-asked"), "egress", &["query"], &served),
        // Told of every subscription under apdl/ (`apdl/*/status` too, which a rule on its
        // own keys would not include); what reaches each subscriber is that one's rules.
        rule(&format!("{id}-is-watched"), "egress", &["declare_subscriber"], &[keys::EVERYTHING.to_owned()]),
    ]
}

/// The AIS node alone publishes and serves the vessels (`apdl/ais/**`).
fn ais_rules() -> Vec<Value> {
    let id = AIS_IDENTITY;
    let ais = [keys::AIS.to_owned()];
    vec![
        rule(&format!("{id}-publishes"), "ingress", &["put", "delete"], &ais),
        rule(&format!("{id}-serves"), "ingress", &["declare_queryable", "reply"], &ais),
        rule(&format!("{id}-is-asked"), "egress", &["query"], &ais),
        rule(&format!("{id}-is-watched"), "egress", &["declare_subscriber"], &[keys::EVERYTHING.to_owned()]),
    ]
}

/// What every observer may do, and so every operator too.
fn watching_rules(role: &str) -> Vec<Value> {
    let watched = [keys::telemetry("*"), keys::status("*"), keys::AIS.to_owned()];
    let alive = [keys::alive("*")];
    // Read-only questions: answered from memory, changing nothing.
    let reads = [keys::journal("*"), keys::ships("*"), keys::AIS.to_owned()];
    vec![
        rule(&format!("{role}-subscribes"), "ingress", &["declare_subscriber"], &watched),
        rule(&format!("{role}-receives"), "egress", &["put", "delete"], &watched),
        rule(&format!("{role}-reads"), "ingress", &["query"], &reads),
        rule(&format!("{role}-is-told"), "egress", &["reply", "declare_queryable"], &reads),
        rule(&format!("{role}-asks-alive"), "ingress", &["liveliness_query", "declare_liveliness_subscriber"], &alive),
        rule(&format!("{role}-sees-alive"), "egress", &["liveliness_token"], &alive),
    ]
}

/// What an operator may do beyond watching: command every station.
fn commanding_rules() -> Vec<Value> {
    let cmd = [keys::commands("*")];
    vec![
        rule("operator-commands", "ingress", &["query"], &cmd),
        rule("operator-is-answered", "egress", &["reply", "declare_queryable"], &cmd),
        rule("operator-subscribes-all", "ingress", &["declare_subscriber"], &[keys::EVERYTHING.to_owned()]),
        rule("operator-receives-all", "egress", &["put"], &[keys::EVERYTHING.to_owned()]),
    ]
}

fn subject(id: &str) -> Value {
    // Both must match: the password's username and the certificate's common name.
    json!({ "id": id, "usernames": [id], "cert_common_names": [id] })
}

/// The router's `access_control` section for these stations and users (and the AIS node).
pub fn access_control(stations: &[String], users: &[(String, Role)], ais: bool) -> Value {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    if ais {
        let own = ais_rules();
        policies.push(json!({ "id": format!("{AIS_IDENTITY}-policy"), "rules": own.iter().map(|r| r["id"].clone()).collect::<Vec<_>>(), "subjects": [AIS_IDENTITY] }));
        rules.extend(own);
        subjects.push(subject(AIS_IDENTITY));
    }
    for unit in stations {
        let id = station_identity(unit);
        let own = station_rules(unit);
        policies.push(json!({ "id": format!("{id}-policy"), "rules": own.iter().map(|r| r["id"].clone()).collect::<Vec<_>>(), "subjects": [id] }));
        rules.extend(own);
        subjects.push(subject(&id));
    }
    for (name, _) in users {
        subjects.push(subject(name));
    }
    let of_role = |role: Role| users.iter().filter(|(_, r)| *r == role).map(|(n, _)| n.clone()).collect::<Vec<_>>();
    let ids = |rs: &[Value]| rs.iter().map(|r| r["id"].clone()).collect::<Vec<_>>();
    let (operators, observers) = (of_role(Role::Operator), of_role(Role::Observer));
    if !operators.is_empty() {
        let mut own = watching_rules("operator");
        own.extend(commanding_rules());
        policies.push(json!({ "id": "operators", "rules": ids(&own), "subjects": operators }));
        rules.extend(own);
    }
    if !observers.is_empty() {
        let own = watching_rules("observer");
        policies.push(json!({ "id": "observers", "rules": ids(&own), "subjects": observers }));
        rules.extend(own);
    }
    json!({ "enabled": true, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_unique_and_every_policy_names_known_rules_and_subjects() {
        let acl = access_control(&["a".into(), "b".into()], &[("operator".into(), Role::Operator), ("observer".into(), Role::Observer)], true);
        let ids = |k: &str| acl[k].as_array().unwrap().iter().map(|v| v["id"].as_str().unwrap().to_owned()).collect::<Vec<_>>();
        for k in ["rules", "subjects"] {
            let v = ids(k);
            let set: std::collections::HashSet<_> = v.iter().collect();
            assert_eq!(set.len(), v.len(), "{k} ids repeat");
        }
        let (rules, subjects) = (ids("rules"), ids("subjects"));
        for p in acl["policies"].as_array().unwrap() {
            assert!(p["rules"].as_array().unwrap().iter().all(|r| rules.contains(&r.as_str().unwrap().to_owned())));
            assert!(p["subjects"].as_array().unwrap().iter().all(|s| subjects.contains(&s.as_str().unwrap().to_owned())));
        }
        // An observer's policy lets it send nothing but subscriptions, liveliness questions
        // and read-only questions (journals, ships, vessels: answered from memory).
        let observer = acl["policies"].as_array().unwrap().iter().find(|p| p["id"] == "observers").unwrap();
        for r in observer["rules"].as_array().unwrap() {
            let rule = acl["rules"].as_array().unwrap().iter().find(|x| x["id"] == *r).unwrap();
            let m: Vec<&str> = rule["messages"].as_array().unwrap().iter().map(|m| m.as_str().unwrap()).collect();
            let keys: Vec<&str> = rule["key_exprs"].as_array().unwrap().iter().map(|k| k.as_str().unwrap()).collect();
            let reads = [keys::journal("*"), keys::ships("*"), keys::AIS.to_owned()];
            let only_reads = m == ["query"] && keys.iter().all(|k| reads.iter().any(|r| r == k));
            let sends = ["put", "delete", "query", "reply", "declare_queryable", "liveliness_token"];
            assert!(only_reads || !(rule["flows"][0] == "ingress" && sends.iter().any(|s| m.contains(s))), "{rule}");
        }
        // Only the AIS node sends anything under apdl/ais/ but questions and subscriptions.
        for r in acl["rules"].as_array().unwrap() {
            let keys: Vec<&str> = r["key_exprs"].as_array().unwrap().iter().map(|k| k.as_str().unwrap()).collect();
            let m: Vec<&str> = r["messages"].as_array().unwrap().iter().map(|m| m.as_str().unwrap()).collect();
            let sends_ships = r["flows"][0] == "ingress" && keys.iter().any(|k| k.starts_with("apdl/ais")) && m.iter().any(|x| ["put", "delete", "reply", "declare_queryable"].contains(x));
            assert!(!sends_ships || r["id"].as_str().unwrap().starts_with(AIS_IDENTITY), "{r}");
        }
    }
}
