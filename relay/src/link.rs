//! The zenoh side of a relay: endpoints, TLS (on QUIC) with client certificates, and
//! access control that admits only the far relay's certificate and only
//! the run's keys, each in the direction its route goes.
//!
//! Built as zenoh's own JSON5 configuration, so what the relay asks for can
//! be read (and logged) in zenoh's terms.

use crate::routes::{Direction, Route, key};
use serde_json::{Value, json};
use shared_types::bus::RunId;
use std::path::PathBuf;

/// How long a silent link lives, ms (zenoh's lease; 4 keep-alives in it).
pub const LEASE_MS: u64 = 3000;

/// Certificates of one host (PEM files).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TlsFiles {
    /// The certificate authority both hosts trust.
    pub ca: PathBuf,
    /// This host's certificate (its common name is what the far side's
    /// access control admits).
    pub cert: PathBuf,
    /// This host's private key.
    pub key: PathBuf,
}

/// How this relay reaches the other host.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LinkConfig {
    /// Endpoints to listen on, zenoh syntax (`quic/127.0.0.1:7447`).
    pub listen: Vec<String>,
    /// Endpoints of the far relay to connect to (retried until it answers,
    /// and again after the link drops).
    pub connect: Vec<String>,
    /// TLS with client certificates; `None` only on an explicit insecure
    /// plain-TCP link (then anyone who reaches the port may publish and
    /// read the run's routes).
    pub tls: Option<TlsFiles>,
    /// Common names of the far hosts' certificates that may exchange the
    /// run's keys with this relay; every other peer is denied everything.
    pub peers: Vec<String>,
}

/// Errors in the link settings, named as the user gave them.
#[derive(Debug, thiserror::Error)]
pub enum LinkConfigError {
    /// A TLS file is missing or unreadable.
    #[error("{what} `{path}` cannot be read: {reason}")]
    Unreadable {
        /// Which file (`--tls-ca`, ...).
        what: &'static str,
        /// Its path.
        path: String,
        /// The OS's reason.
        reason: String,
    },
    /// An endpoint is not `quic/HOST:PORT` (or `tcp/HOST:PORT` when insecure).
    #[error("endpoint `{0}`: use quic/HOST:PORT (or tcp/HOST:PORT with --insecure-tcp)")]
    Endpoint(String),
    /// TLS without a peer name would admit nobody.
    #[error("--peer-name is needed with TLS: the common name of the far host's certificate")]
    NoPeer,
    /// Neither listening nor connecting.
    #[error("give --listen or --connect (or both): a relay with neither reaches nobody")]
    Unreachable,
    /// zenoh refused the configuration.
    #[error("zenoh refused the link configuration: {0}")]
    Zenoh(String),
}

impl LinkConfig {
    /// Checks the settings before zenoh sees them: each endpoint's protocol
    /// matches the TLS choice, the files are readable, a peer is named.
    pub fn check(&self) -> Result<(), LinkConfigError> {
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(LinkConfigError::Unreachable);
        }
        // TLS rides on QUIC, not on zenoh's TLS-over-TCP link: that one
        // reads and writes one rustls stream from two tasks at once
        // (eclipse-zenoh/zenoh#2557), which crashed a relay under two-way
        // load here (see docs/architecture.md); QUIC keeps the two apart.
        let proto = if self.tls.is_some() { "quic/" } else { "tcp/" };
        for e in self.listen.iter().chain(&self.connect) {
            let ok = e.strip_prefix(proto).is_some_and(|rest| {
                rest.rsplit_once(':')
                    .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok())
            });
            if !ok {
                return Err(LinkConfigError::Endpoint(e.clone()));
            }
        }
        if let Some(tls) = &self.tls {
            for (what, path) in [
                ("--tls-ca", &tls.ca),
                ("--tls-cert", &tls.cert),
                ("--tls-key", &tls.key),
            ] {
                std::fs::metadata(path).map_err(|e| LinkConfigError::Unreadable {
                    what,
                    path: path.display().to_string(),
                    reason: e.to_string(),
                })?;
            }
            if self.peers.is_empty() {
                return Err(LinkConfigError::NoPeer);
            }
        }
        Ok(())
    }

    /// The zenoh configuration for a relay of `run` carrying `routes`.
    pub fn zenoh_json(&self, run: &RunId, routes: &[Route]) -> Value {
        let mut cfg = json!({
            "mode": "peer",
            "listen": { "endpoints": self.listen },
            "connect": {
                "endpoints": self.connect,
                // keep trying, quickly: a dropped link comes back in well
                // under a second once the network does
                "timeout_ms": -1,
                "exit_on_failure": false,
                "retry": { "period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5 },
            },
            // explicit endpoints only: nothing found by multicast or gossip
            "scouting": {
                "multicast": { "enabled": false },
                "gossip": { "enabled": false },
            },
            "access_control": acl(run, routes, self.tls.is_some().then_some(&self.peers[..])),
            // a link that goes silent (no FIN: a cable, a switch) is
            // declared dead after 3 s rather than zenoh's 10
            "transport": { "link": { "tx": { "lease": LEASE_MS, "keep_alive": 4 } } },
        });
        if let Some(tls) = &self.tls {
            let path = |p: &PathBuf| p.display().to_string();
            cfg["transport"]["link"]["tls"] = json!({
                "root_ca_certificate": path(&tls.ca),
                "listen_certificate": path(&tls.cert),
                "listen_private_key": path(&tls.key),
                "connect_certificate": path(&tls.cert),
                "connect_private_key": path(&tls.key),
                // both ends show a certificate of the run's authority
                "enable_mtls": true,
                "verify_name_on_connect": true,
            });
        }
        cfg
    }

    /// [`LinkConfig::zenoh_json`] as zenoh's own configuration.
    pub fn zenoh_config(
        &self,
        run: &RunId,
        routes: &[Route],
    ) -> Result<zenoh::Config, LinkConfigError> {
        self.check()?;
        let text = self.zenoh_json(run, routes).to_string();
        zenoh::Config::from_json5(&text).map_err(|e| LinkConfigError::Zenoh(e.to_string()))
    }
}

/// Access control: deny by default; the far relay (by certificate name on
/// TLS) may publish only what this relay imports, receive only what it
/// exports, and query only latched exports. Declarations are allowed on
/// this relay's route keys alone, so nothing else of `elhplan/<run>/**`, or
/// outside it, flows either way.
fn acl(run: &RunId, routes: &[Route], peers: Option<&[String]>) -> Value {
    let keys = |dir: Direction, latched_only: bool| -> Vec<String> {
        routes
            .iter()
            .filter(|r| r.direction == dir && (!latched_only || r.latched()))
            .map(|r| key(run, r.topic))
            .collect()
    };
    // declarations on this relay's own routes alone (both ways: the far
    // relay subscribes to what this one exports, and the other way round)
    let mut rules = vec![json!({
        "id": "declare",
        "messages": ["declare_subscriber", "declare_queryable"],
        "flows": ["ingress", "egress"],
        "key_exprs": routes.iter().map(|r| key(run, r.topic)).collect::<Vec<_>>(),
        "permission": "allow",
    })];
    let mut push = |id: &str, messages: &[&str], flow: &str, k: Vec<String>| {
        if !k.is_empty() {
            rules.push(json!({
                "id": id, "messages": messages, "flows": [flow],
                "key_exprs": k, "permission": "allow",
            }));
        }
    };
    push(
        "imports-in",
        &["put"],
        "ingress",
        keys(Direction::Import, false),
    );
    push(
        "exports-out",
        &["put"],
        "egress",
        keys(Direction::Export, false),
    );
    // late joiners: the far relay asks for a latched export, this one answers
    push(
        "latched-asked",
        &["query"],
        "ingress",
        keys(Direction::Export, true),
    );
    push(
        "latched-answer",
        &["reply"],
        "egress",
        keys(Direction::Export, true),
    );
    push(
        "latched-ask",
        &["query"],
        "egress",
        keys(Direction::Import, true),
    );
    push(
        "latched-answered",
        &["reply"],
        "ingress",
        keys(Direction::Import, true),
    );
    let ids: Vec<Value> = rules.iter().map(|r| r["id"].clone()).collect();
    let subject = match peers {
        Some(names) => json!({ "id": "far-relay", "cert_common_names": names }),
        None => json!({ "id": "far-relay" }),
    };
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [subject],
        "policies": [{ "id": "relay", "rules": ids, "subjects": ["far-relay"] }],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::routes::{Side, routes};
    use shared_types::ids::RobotId;

    fn link(tls: bool) -> LinkConfig {
        LinkConfig {
            listen: vec![
                if tls {
                    "quic/127.0.0.1:7447"
                } else {
                    "tcp/127.0.0.1:7447"
                }
                .into(),
            ],
            connect: vec![],
            tls: tls.then(|| TlsFiles {
                ca: "/nonexistent/ca.pem".into(),
                cert: "/nonexistent/c.pem".into(),
                key: "/nonexistent/k.pem".into(),
            }),
            peers: vec!["planner".into()],
        }
    }

    #[test]
    fn acl_admits_each_route_in_its_own_direction_only() {
        let run = RunId::new("acl1").expect("valid");
        let r = routes(Side::Robots, &[RobotId(0)]);
        let cfg = link(true).zenoh_json(&run, &r);
        let acl = &cfg["access_control"];
        assert_eq!(acl["default_permission"], "deny");
        let rule = |id: &str| {
            acl["rules"]
                .as_array()
                .and_then(|a| a.iter().find(|x| x["id"] == id))
                .cloned()
                .unwrap_or(Value::Null)
        };
        // the robot host takes actions and the estop in, sends reports out
        let inn = rule("imports-in");
        let keys: Vec<&str> = inn["key_exprs"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        assert_eq!(keys, ["elhplan/acl1/estop", "elhplan/acl1/robot0/action"]);
        assert_eq!(inn["flows"], json!(["ingress"]));
        let out = rule("exports-out").to_string();
        assert!(
            out.contains("robot0/report") && !out.contains("action"),
            "{out}"
        );
        assert_eq!(acl["subjects"][0]["cert_common_names"], json!(["planner"]));
        assert_eq!(cfg["scouting"]["multicast"]["enabled"], false);
        assert_eq!(cfg["transport"]["link"]["tls"]["enable_mtls"], true);
    }

    #[test]
    fn bad_settings_are_named() {
        let mut l = link(false);
        l.listen = vec!["quic/127.0.0.1:7447".into()];
        let e = l.check().unwrap_err().to_string();
        assert!(
            e.contains("quic/127.0.0.1:7447") && e.contains("--insecure-tcp"),
            "{e}"
        );
        let e = link(true).check().unwrap_err().to_string();
        assert!(
            e.contains("--tls-ca") && e.contains("/nonexistent/ca.pem"),
            "{e}"
        );
        let mut l = link(false);
        l.listen.clear();
        assert!(
            l.check()
                .unwrap_err()
                .to_string()
                .contains("--listen or --connect")
        );
        let mut l = link(false);
        l.listen = vec!["tcp/127.0.0.1:notaport".into()];
        assert!(matches!(l.check(), Err(LinkConfigError::Endpoint(_))));
    }

    #[test]
    fn zenoh_accepts_the_configuration() {
        let run = RunId::new("acl2").expect("valid");
        let r = routes(Side::Planner, &[RobotId(0), RobotId(1)]);
        let cfg = link(false).zenoh_config(&run, &r);
        assert!(cfg.is_ok(), "{:?}", cfg.err());
    }
}
