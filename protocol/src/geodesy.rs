//! WGS-84 geodesy: geodetic ↔ ECEF ↔ local ENU / NED about a fleet origin.
//!
//! Exact ellipsoidal formulas (no flat-earth approximation). All conversions between the
//! geodetic world and the fleet frame go through [`FleetOrigin`]; no other code converts.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// WGS-84 semi-major axis.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS-84 semi-minor axis.
pub const WGS84_B_M: f64 = WGS84_A_M * (1.0 - WGS84_F);
/// First eccentricity squared.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A point on or above the WGS-84 ellipsoid. Latitude and longitude in degrees (as MAVLink and
/// GPS receivers report them), height above the ellipsoid in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geodetic {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

impl Geodetic {
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        Geodetic {
            lat_deg,
            lon_deg,
            alt_m,
        }
    }

    /// Geodetic → Earth-centred Earth-fixed (metres).
    pub fn to_ecef(&self) -> Vector3<f64> {
        let (lat, lon) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (sl, cl) = lat.sin_cos();
        let n = WGS84_A_M / (1.0 - WGS84_E2 * sl * sl).sqrt();
        Vector3::new(
            (n + self.alt_m) * cl * lon.cos(),
            (n + self.alt_m) * cl * lon.sin(),
            (n * (1.0 - WGS84_E2) + self.alt_m) * sl,
        )
    }

    /// ECEF → geodetic. Newton iteration on the latitude (Bowring's start); converges to
    /// machine precision in ≤ 4 steps for any point outside the Earth's core.
    pub fn from_ecef(ecef: &Vector3<f64>) -> Self {
        let (x, y, z) = (ecef.x, ecef.y, ecef.z);
        let p = (x * x + y * y).sqrt();
        let lon = y.atan2(x);
        if p < 1e-9 {
            // On the polar axis.
            let lat = if z >= 0.0 { 90.0 } else { -90.0 };
            return Geodetic::new(lat, 0.0, z.abs() - WGS84_B_M);
        }
        // Bowring's initial guess via the parametric latitude.
        let ep2 = WGS84_E2 / (1.0 - WGS84_E2);
        let beta = (WGS84_A_M * z).atan2(WGS84_B_M * p);
        let mut lat = (z + ep2 * WGS84_B_M * beta.sin().powi(3)).atan2(p - WGS84_E2 * WGS84_A_M * beta.cos().powi(3));
        for _ in 0..5 {
            let sl = lat.sin();
            let n = WGS84_A_M / (1.0 - WGS84_E2 * sl * sl).sqrt();
            let next = (z + WGS84_E2 * n * sl).atan2(p);
            let done = (next - lat).abs() < 1e-15;
            lat = next;
            if done {
                break;
            }
        }
        let (sl, cl) = lat.sin_cos();
        let n = WGS84_A_M / (1.0 - WGS84_E2 * sl * sl).sqrt();
        // Height formula that stays accurate near the poles.
        let alt = if cl.abs() > 1e-3 {
            p / cl - n
        } else {
            z / sl - n * (1.0 - WGS84_E2)
        };
        Geodetic::new(lat.to_degrees(), lon.to_degrees(), alt)
    }
}

/// The fleet frame: a local East-North-Up frame tangent to the ellipsoid at a surveyed origin
/// shared by every MAV and the ground station. "World" in this code base means this frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FleetOrigin {
    pub origin: Geodetic,
    #[serde(skip)]
    cache: Option<OriginCache>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct OriginCache {
    ecef_m: Vector3<f64>,
    /// Rows are the E, N, U unit vectors in ECEF.
    enu_from_ecef: Matrix3<f64>,
}

impl FleetOrigin {
    pub fn new(origin: Geodetic) -> Self {
        let (lat, lon) = (origin.lat_deg.to_radians(), origin.lon_deg.to_radians());
        let (sl, cl) = lat.sin_cos();
        let (so, co) = lon.sin_cos();
        let enu_from_ecef = Matrix3::new(
            -so,
            co,
            0.0, //
            -sl * co,
            -sl * so,
            cl, //
            cl * co,
            cl * so,
            sl,
        );
        FleetOrigin {
            origin,
            cache: Some(OriginCache {
                ecef_m: origin.to_ecef(),
                enu_from_ecef,
            }),
        }
    }

    fn cache(&self) -> OriginCache {
        // A deserialised origin has no cache yet; recompute (cheap, and keeps serde simple).
        self.cache
            .unwrap_or_else(|| FleetOrigin::new(self.origin).cache.expect("set by new"))
    }

    pub fn ecef_to_enu(&self, ecef: &Vector3<f64>) -> Vector3<f64> {
        let c = self.cache();
        c.enu_from_ecef * (ecef - c.ecef_m)
    }

    pub fn enu_to_ecef(&self, enu: &Vector3<f64>) -> Vector3<f64> {
        let c = self.cache();
        c.ecef_m + c.enu_from_ecef.transpose() * enu
    }

    pub fn geodetic_to_enu(&self, g: &Geodetic) -> Vector3<f64> {
        self.ecef_to_enu(&g.to_ecef())
    }

    pub fn enu_to_geodetic(&self, enu: &Vector3<f64>) -> Geodetic {
        Geodetic::from_ecef(&self.enu_to_ecef(enu))
    }

    pub fn geodetic_to_ned(&self, g: &Geodetic) -> Vector3<f64> {
        crate::frames::enu_to_ned(&self.geodetic_to_enu(g))
    }

    pub fn ned_to_geodetic(&self, ned: &Vector3<f64>) -> Geodetic {
        self.enu_to_geodetic(&crate::frames::ned_to_enu(ned))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
        (a - b).norm() < tol
    }

    #[test]
    fn ecef_of_special_points_is_exact() {
        let eq = Geodetic::new(0.0, 0.0, 0.0).to_ecef();
        assert!(close(&eq, &Vector3::new(WGS84_A_M, 0.0, 0.0), 1e-6));
        let east = Geodetic::new(0.0, 90.0, 100.0).to_ecef();
        assert!(close(&east, &Vector3::new(0.0, WGS84_A_M + 100.0, 0.0), 1e-6));
        let pole = Geodetic::new(90.0, 0.0, 0.0).to_ecef();
        // b = 6356752.314245 m (published WGS-84 semi-minor axis).
        assert!(close(&pole, &Vector3::new(0.0, 0.0, 6_356_752.314_245), 1e-5));
    }

    #[test]
    fn published_reference_pairs() {
        // Reference values computed with PROJ 9.5.1 (pyproj 3.7.2, EPSG:4979 → EPSG:4978).
        let cases = [
            (
                (48.137_154, 11.576_124, 519.0),
                (4_177_969.886_034, 855_799.825_721, 4_727_453.774_308),
            ),
            (
                (-33.856_784, 151.215_297, 5.0),
                (-4_646_973.009_343, 2_553_079.638_935, -3_533_268.439_302),
            ),
            (
                (47.397_742, 8.545_594, 488.0),
                (4_277_551.168_822, 642_764.676_214, 4_672_168.685_565),
            ),
        ];
        for ((lat, lon, h), (x, y, z)) in cases {
            let g = Geodetic::new(lat, lon, h);
            let e = g.to_ecef();
            assert!(close(&e, &Vector3::new(x, y, z), 2e-3), "{g:?} → {e:?}");
            let back = Geodetic::from_ecef(&Vector3::new(x, y, z));
            assert!((back.lat_deg - lat).abs() < 1e-9 && (back.lon_deg - lon).abs() < 1e-9);
            assert!((back.alt_m - h).abs() < 2e-3);
        }
    }

    #[test]
    fn geodetic_round_trip_everywhere() {
        for lat in [-89.999, -60.0, -10.5, 0.0, 33.3, 47.4, 80.0, 89.9999] {
            for lon in [-179.9, -45.0, 0.0, 8.5, 120.0] {
                for h in [-100.0, 0.0, 500.0, 10_000.0] {
                    let g = Geodetic::new(lat, lon, h);
                    let back = Geodetic::from_ecef(&g.to_ecef());
                    let d = (back.to_ecef() - g.to_ecef()).norm();
                    assert!(d < 1e-6, "round trip error {d} m at {g:?}");
                    assert!((back.alt_m - h).abs() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn enu_round_trip_below_a_millimetre_over_10_km() {
        let o = FleetOrigin::new(Geodetic::new(47.397_742, 8.545_594, 488.0));
        assert!(o.geodetic_to_enu(&o.origin).norm() < 1e-6);
        for enu in [
            Vector3::new(10_000.0, 0.0, 0.0),
            Vector3::new(0.0, 10_000.0, 30.0),
            Vector3::new(-7_071.0, 7_071.0, -20.0),
            Vector3::new(3.0, -4.0, 8.0),
        ] {
            let g = o.enu_to_geodetic(&enu);
            let back = o.geodetic_to_enu(&g);
            assert!((back - enu).norm() < 1e-3, "{enu:?} -> {back:?}");
        }
    }

    #[test]
    fn enu_axes_point_east_north_up() {
        let o = FleetOrigin::new(Geodetic::new(47.0, 8.0, 400.0));
        let north = o.geodetic_to_enu(&Geodetic::new(47.0001, 8.0, 400.0));
        assert!(north.y > 11.0 && north.x.abs() < 1e-3);
        let east = o.geodetic_to_enu(&Geodetic::new(47.0, 8.0001, 400.0));
        assert!(east.x > 7.0 && east.y.abs() < 1e-3);
        let up = o.geodetic_to_enu(&Geodetic::new(47.0, 8.0, 410.0));
        assert!((up.z - 10.0).abs() < 1e-6);
        let ned = o.geodetic_to_ned(&Geodetic::new(47.0001, 8.0, 410.0));
        assert!(ned.x > 11.0 && (ned.z + 10.0).abs() < 1e-3);
        let g = o.ned_to_geodetic(&ned);
        assert!((g.lat_deg - 47.0001).abs() < 1e-10);
    }
}
