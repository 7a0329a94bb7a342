//! Controller inputs made from the range and bearing board (chapter 9): the
//! eight bearing sectors of section 9.1.2 and the mean relative heading of
//! section 9.3.1.

use std::f64::consts::{PI, TAU};

use protocol::RabObservation;

/// Number of bearing sectors (section 9.1.2: "dividing the bearing into eight
/// sectors").
pub const RAB_SECTORS: usize = 8;

/// Maximum range of the range and bearing board, metres (section 9.1.2:
/// "the maximum possible range, which is 3.3 meters").
pub const RAB_MAX_RANGE: f64 = 3.3;

/// Angular width of one sector, radians.
const SECTOR_WIDTH: f64 = TAU / RAB_SECTORS as f64;

/// The sector a bearing (radians, robot frame, counter-clockwise from the
/// heading) falls into.
///
/// The thesis does not say where the sectors start. Sector 0 is centred on
/// the robot's heading, so the layout is symmetric left-right and front-back:
/// 0 front, 1 front-left, 2 left, 3 back-left, 4 back, 5 back-right, 6 right,
/// 7 front-right. Each sector is half-open, `[centre - 22.5 deg, centre +
/// 22.5 deg)`. Any finite angle is accepted (it is wrapped first).
pub fn sector_of(bearing: f64) -> usize {
    let shifted = (bearing + SECTOR_WIDTH / 2.0).rem_euclid(TAU);
    // rem_euclid may return exactly TAU for tiny negative inputs.
    ((shifted / SECTOR_WIDTH) as usize) % RAB_SECTORS
}

/// Section 9.1.2: the eight range and bearing inputs `rb_1..rb_8`. The
/// activation of a sector is found by "taking the minimum range value measured in that
/// sector and dividing it by the maximum possible range".
///
/// A sector with no neighbour in it reads 1, as if its nearest neighbour were
/// at the maximum range: the thesis leaves this case open, and 1 is the value
/// the activation tends to as a neighbour leaves range, so a neighbour
/// disappearing does not make the input jump. Values are clamped to [0, 1].
pub fn sector_inputs(rab: &[RabObservation]) -> [f64; RAB_SECTORS] {
    let mut nearest = [RAB_MAX_RANGE; RAB_SECTORS];
    for o in rab {
        let k = sector_of(o.bearing);
        nearest[k] = nearest[k].min(o.range);
    }
    nearest.map(|r| (r / RAB_MAX_RANGE).clamp(0.0, 1.0))
}

/// Section 9.3.1: "the average of the headings among all the neighboring
/// robots, in the robot's own coordinate system and normalized to the
/// interval [-1, 1]".
///
/// The average of angles is the circular mean (the direction of the sum of
/// unit vectors), so that headings of +179 and -179 degrees average to 180
/// and not to 0; it is divided by pi to land in [-1, 1]. Neighbours whose
/// relative heading could not be estimated (`None`) are left out. With no
/// heading at all, or headings that cancel exactly, the input is 0 (no
/// preferred turn).
pub fn mean_relative_heading(rab: &[RabObservation]) -> f64 {
    let (mut sin, mut cos) = (0.0, 0.0);
    for h in rab.iter().filter_map(|o| o.relative_heading) {
        sin += h.sin();
        cos += h.cos();
    }
    if sin == 0.0 && cos == 0.0 {
        return 0.0;
    }
    (sin.atan2(cos) / PI).clamp(-1.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seen(range: f64, bearing_deg: f64, heading_deg: Option<f64>) -> RabObservation {
        RabObservation {
            robot: 1,
            range,
            bearing: bearing_deg.to_radians(),
            relative_heading: heading_deg.map(f64::to_radians),
        }
    }

    #[test]
    fn sectors_are_centred_on_the_heading() {
        assert_eq!(sector_of(0.0), 0);
        assert_eq!(sector_of(22.0f64.to_radians()), 0);
        assert_eq!(sector_of(-22.0f64.to_radians()), 0);
        assert_eq!(sector_of(23.0f64.to_radians()), 1);
        assert_eq!(sector_of(90.0f64.to_radians()), 2);
        assert_eq!(sector_of(180.0f64.to_radians()), 4);
        assert_eq!(sector_of(-180.0f64.to_radians()), 4);
        assert_eq!(sector_of(-90.0f64.to_radians()), 6);
        assert_eq!(sector_of(-23.0f64.to_radians()), 7);
        assert_eq!(sector_of(-1e-300), 0);
    }

    #[test]
    fn sector_input_is_nearest_range_over_max_range() {
        let rab = [seen(1.65, 0.0, None), seen(0.33, 5.0, None), seen(3.3, 90.0, None), seen(0.66, -90.0, None)];
        let rb = sector_inputs(&rab);
        let expect = [0.1, 1.0, 1.0, 1.0, 1.0, 1.0, 0.2, 1.0];
        for (a, b) in rb.iter().zip(expect) {
            assert!((a - b).abs() < 1e-12, "{rb:?}");
        }
        assert_eq!(sector_inputs(&[]), [1.0; RAB_SECTORS]);
    }

    #[test]
    fn mean_heading_is_circular_and_normalised() {
        assert_eq!(mean_relative_heading(&[]), 0.0);
        assert_eq!(mean_relative_heading(&[seen(1.0, 0.0, None)]), 0.0);
        let h = mean_relative_heading(&[seen(1.0, 0.0, Some(90.0)), seen(1.0, 0.0, Some(0.0))]);
        assert!((h - 0.25).abs() < 1e-12, "{h}");
        // +170 and -170 degrees average to 180 (input +-1), not to 0.
        let h = mean_relative_heading(&[seen(1.0, 0.0, Some(170.0)), seen(1.0, 0.0, Some(-170.0))]);
        assert!((h.abs() - 1.0).abs() < 1e-12, "{h}");
        let h = mean_relative_heading(&[seen(1.0, 0.0, Some(-45.0)), seen(1.0, 0.0, None)]);
        assert!((h + 0.25).abs() < 1e-12, "{h}");
    }
}
