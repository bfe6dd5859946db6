//! Who can reach the server's session, from the endpoints it listens on: the policy behind
//! `[server] allow_control` (control is served to loopback and unix sockets, or beyond them only
//! over TLS with access control, unless the configuration allows it).

use std::fmt;
use std::net::IpAddr;

/// Who can reach the session.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Exposure {
    /// Only this machine: loopback addresses, unix sockets, or no listener at all.
    #[default]
    Local,
    /// Over TLS with access control on every endpoint beyond loopback.
    Secured,
    /// Beyond loopback without TLS and access control: these endpoints.
    Open {
        /// The endpoints that reach beyond this machine.
        endpoints: Vec<String>,
    },
}

impl Exposure {
    /// The exposure of a session listening on `listen` (Zenoh endpoints such as
    /// `tcp/127.0.0.1:7447`, `unixsock-stream/path`, `tls/0.0.0.0:7448`), with access control
    /// enabled or not.
    pub fn of_endpoints(listen: &[String], access_control: bool) -> Self {
        let open: Vec<String> = listen.iter().filter(|e| !is_local(e)).cloned().collect();
        if open.is_empty() {
            Self::Local
        } else if access_control && open.iter().all(|e| e.starts_with("tls/")) {
            Self::Secured
        } else {
            Self::Open { endpoints: open }
        }
    }

    /// The exposure of a session opened with `config` (its `listen/endpoints`, or Zenoh's
    /// default listener of the mode when there are none, and `access_control/enabled`).
    #[cfg(feature = "zenoh")]
    pub fn of_zenoh_config(config: &zenoh::Config) -> Self {
        let read = |key: &str| -> serde_json::Value {
            let text = config.get_json(key).unwrap_or_default();
            serde_json::from_str(&text).unwrap_or(serde_json::Value::Null)
        };
        let listed: Vec<String> = match read("listen/endpoints") {
            serde_json::Value::Array(a) => a
                .iter()
                .filter_map(|v| v.as_str())
                .map(str::to_owned)
                .collect(),
            // Per mode: `{ router: [...], peer: [...] }`; take them all.
            serde_json::Value::Object(m) => m
                .values()
                .filter_map(|v| v.as_array())
                .flatten()
                .filter_map(|v| v.as_str())
                .map(str::to_owned)
                .collect(),
            _ => Vec::new(),
        };
        let mode = read("mode");
        let listen = if listed.is_empty() && mode.as_str() != Some("client") {
            vec!["tcp/[::]:0 (Zenoh's default listener)".to_owned()]
        } else {
            listed
        };
        let access_control = read("access_control/enabled").as_bool() == Some(true);
        Self::of_endpoints(&listen, access_control)
    }

    /// `true` when control may be served without `allow_control` (local or secured).
    pub fn is_local(&self) -> bool {
        !matches!(self, Self::Open { .. })
    }
}

impl fmt::Display for Exposure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Local => write!(f, "listening on loopback only"),
            Self::Secured => write!(f, "listening beyond loopback over TLS with access control"),
            Self::Open { endpoints } => write!(
                f,
                "listening beyond loopback without TLS and access control on {}",
                endpoints.join(", ")
            ),
        }
    }
}

/// Whether a Zenoh endpoint only reaches this machine.
fn is_local(endpoint: &str) -> bool {
    let Some((protocol, rest)) = endpoint.split_once('/') else {
        return false;
    };
    if protocol.starts_with("unixsock") || protocol == "unixpipe" {
        return true;
    }
    let address = rest.split(['#', '?']).next().unwrap_or_default();
    let host = match address.strip_prefix('[') {
        Some(v6) => v6.split(']').next().unwrap_or_default(),
        None => address.rsplit_once(':').map_or(address, |(h, _)| h),
    };
    host == "localhost" || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn of(listen: &[&str], acl: bool) -> Exposure {
        let listen: Vec<String> = listen.iter().map(|s| (*s).to_owned()).collect();
        Exposure::of_endpoints(&listen, acl)
    }

    #[test]
    fn loopback_and_unix_sockets_are_local() {
        let local = [
            "tcp/127.0.0.1:7447",
            "tcp/[::1]:7447",
            "tcp/localhost:1",
            "unixsock-stream//tmp/s.sock",
        ];
        assert_eq!(of(&local, false), Exposure::Local);
        assert_eq!(of(&[], false), Exposure::Local);
    }

    #[test]
    fn any_address_without_tls_and_acl_is_open() {
        for e in [
            "tcp/0.0.0.0:7447",
            "tcp/[::]:0",
            "tcp/192.168.1.2:7447",
            "tls/0.0.0.0:7448",
        ] {
            assert!(!of(&[e], false).is_local(), "{e}");
        }
        assert!(!of(&["tcp/0.0.0.0:7447"], true).is_local());
        assert_eq!(of(&["tls/0.0.0.0:7448"], true), Exposure::Secured);
    }
}
