//! Where a measurement spends its time: wall-clock seconds per stage of
//! [`super::measure_image`], summed over images (`binast measure --stage-times`). Timings
//! never enter the tables, which stay identical from run to run.

use std::time::Instant;

/// The timed stages, in the order an image passes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Reading the image and its companions (mask, variance).
    Load,
    /// Exposure, WCS, bad pixels, the target's place and motion.
    Exposure,
    /// Background and its subtraction, cosmic rays.
    Sky,
    /// Field-star detection and measurement.
    FieldStars,
    /// The target's aperture, viability and contamination checks.
    Target,
    /// Technique (i), the PSF major-axis orientation.
    MajorAxis,
    /// Technique (ii), the cross-track profile.
    CrossTrack,
    /// Technique (iii), the empirical-PSF fit and its calibration.
    BinaryFit,
    /// Returning the image's memory (its arrays, tens of MB for a PS1 warp).
    Release,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 9] = [
        Stage::Load,
        Stage::Exposure,
        Stage::Sky,
        Stage::FieldStars,
        Stage::Target,
        Stage::MajorAxis,
        Stage::CrossTrack,
        Stage::BinaryFit,
        Stage::Release,
    ];

    /// The stage's name as printed.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Load => "load",
            Stage::Exposure => "exposure, wcs, bad pixels, place",
            Stage::Sky => "sky",
            Stage::FieldStars => "field stars",
            Stage::Target => "target checks",
            Stage::MajorAxis => "technique (i)",
            Stage::CrossTrack => "technique (ii)",
            Stage::BinaryFit => "technique (iii)",
            Stage::Release => "freeing the image",
        }
    }
}

/// Seconds spent per [`Stage`], and the images they were spent on.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    seconds: [f64; Stage::ALL.len()],
    /// Images these times are summed over.
    pub images: usize,
}

impl StageTimes {
    /// No time yet, for one image.
    pub fn of_one_image() -> StageTimes {
        StageTimes {
            images: 1,
            ..StageTimes::default()
        }
    }

    /// Starts timing `stage`: the [`Lap`] adds the time to it until its next stage begins
    /// or the lap is dropped (also on an early return: a rejection's time counts too).
    pub fn lap(&mut self, stage: Stage) -> Lap<'_> {
        Lap {
            times: self,
            stage,
            since: Instant::now(),
        }
    }

    /// Adds another image's (or run's) times to these.
    pub fn add(&mut self, other: &StageTimes) {
        for (a, b) in self.seconds.iter_mut().zip(other.seconds) {
            *a += b;
        }
        self.images += other.images;
    }

    /// Seconds spent in `stage`.
    pub fn seconds(&self, stage: Stage) -> f64 {
        self.seconds[stage as usize]
    }

    /// Seconds spent in all stages.
    pub fn total(&self) -> f64 {
        self.seconds.iter().sum()
    }
}

/// The stage being timed (see [`StageTimes::lap`]).
pub struct Lap<'a> {
    times: &'a mut StageTimes,
    stage: Stage,
    since: Instant,
}

impl Lap<'_> {
    /// Ends the current stage and starts `stage`.
    pub fn next(&mut self, stage: Stage) {
        let now = Instant::now();
        self.times.seconds[self.stage as usize] += (now - self.since).as_secs_f64();
        (self.stage, self.since) = (stage, now);
    }
}

impl Drop for Lap<'_> {
    fn drop(&mut self) {
        self.times.seconds[self.stage as usize] += self.since.elapsed().as_secs_f64();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_add_up_per_stage() {
        let pause = || std::thread::sleep(std::time::Duration::from_millis(5));
        let mut a = StageTimes::default();
        {
            let mut lap = a.lap(Stage::Load);
            pause();
            lap.next(Stage::Sky);
            pause();
        }
        assert!(a.seconds(Stage::Load) >= 0.005 && a.seconds(Stage::Sky) >= 0.005);
        assert_eq!(a.seconds(Stage::BinaryFit), 0.0);
        let mut b = StageTimes::of_one_image();
        b.add(&a);
        b.add(&a);
        assert_eq!(b.seconds(Stage::Sky), 2.0 * a.seconds(Stage::Sky));
        assert_eq!(
            b.total(),
            2.0 * (a.seconds(Stage::Load) + a.seconds(Stage::Sky))
        );
        assert_eq!(b.images, 1);
    }
}
