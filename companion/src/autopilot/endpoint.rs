//! Autopilot endpoint strings, checked before they reach the mavlink crate.

/// Validate an endpoint and return the address string the `mavlink` crate expects.
/// Accepted: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT` (alias `tcp:`),
/// `tcpin:HOST:PORT`, `serial:/dev/X:BAUD`.
pub fn parse_endpoint(s: &str) -> Result<String, String> {
    let (scheme, rest) = s
        .split_once(':')
        .ok_or_else(|| format!("{s:?}: expected SCHEME:ADDRESS"))?;
    let host_port = |rest: &str| -> Result<(), String> {
        let (host, port) = rest
            .rsplit_once(':')
            .ok_or_else(|| format!("{s:?}: expected HOST:PORT after {scheme}:"))?;
        if host.is_empty() {
            return Err(format!("{s:?}: empty host"));
        }
        port.parse::<u16>()
            .map_err(|_| format!("{s:?}: port {port:?} is not a number 0..65535"))?;
        Ok(())
    };
    match scheme {
        "udpin" | "udpout" | "tcpout" | "tcpin" => {
            host_port(rest)?;
            Ok(s.to_string())
        }
        "tcp" => {
            host_port(rest)?;
            Ok(format!("tcpout:{rest}"))
        }
        "serial" => {
            let (dev, baud) = rest
                .rsplit_once(':')
                .ok_or_else(|| format!("{s:?}: expected serial:DEVICE:BAUD"))?;
            if dev.is_empty() {
                return Err(format!("{s:?}: empty serial device"));
            }
            let b: u32 = baud
                .parse()
                .map_err(|_| format!("{s:?}: baud {baud:?} is not a number"))?;
            if b == 0 {
                return Err(format!("{s:?}: baud must be > 0"));
            }
            Ok(s.to_string())
        }
        other => Err(format!(
            "{s:?}: unknown scheme {other:?} (udpin, udpout, tcp, tcpout, tcpin, serial)"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints() {
        assert_eq!(
            parse_endpoint("udpin:127.0.0.1:14550").unwrap(),
            "udpin:127.0.0.1:14550"
        );
        assert_eq!(parse_endpoint("tcp:10.0.0.2:5760").unwrap(), "tcpout:10.0.0.2:5760");
        assert_eq!(
            parse_endpoint("serial:/dev/ttyACM0:921600").unwrap(),
            "serial:/dev/ttyACM0:921600"
        );
        for bad in [
            "",
            "udpin",
            "udpin:127.0.0.1",
            "udpin:127.0.0.1:99999",
            "ftp:a:1",
            "serial:/dev/x:fast",
            "serial::57600",
        ] {
            assert!(parse_endpoint(bad).is_err(), "{bad}");
        }
    }
}
