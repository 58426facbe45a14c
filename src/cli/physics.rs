//! `binast physics hill|vmag|trail`.

use binast::core::Survey;
use binast::orbit::{CERES, SpectralType, apparent_vmag, hill_angle, opposition_trail};
use clap::{Args, Subcommand};
use serde::Serialize;

#[derive(Debug, Subcommand)]
pub enum PhysicsCommand {
    /// Hill radius of a model asteroid and the angle it subtends at opposition.
    Hill(HillArgs),
    /// Apparent V magnitude at zero phase, relative to Ceres (paper eq. 1).
    Vmag(VmagArgs),
    /// Opposition non-sidereal rate of a circular orbit and the trail in one exposure.
    Trail(TrailArgs),
}

#[derive(Debug, Args)]
pub struct HillArgs {
    /// Diameter, km.
    #[arg(long)]
    diameter_km: f64,
    /// Spectral type (S: 3.0 g/cm³, p_V 0.20; C: 1.8 g/cm³, p_V 0.06).
    #[arg(long = "type", value_parser = parse_type)]
    spectral_type: SpectralType,
    /// Semi-major axis, au (> 1).
    #[arg(long)]
    a_au: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
pub struct VmagArgs {
    /// Diameter, km.
    #[arg(long)]
    diameter_km: f64,
    /// Spectral type (sets the albedo: S 0.20, C 0.06).
    #[arg(long = "type", value_parser = parse_type)]
    spectral_type: SpectralType,
    /// Heliocentric distance, au.
    #[arg(long)]
    r_au: f64,
    /// Geocentric distance, au.
    #[arg(long)]
    delta_au: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
pub struct TrailArgs {
    /// Semi-major axis, au (> 1).
    #[arg(long)]
    a_au: f64,
    /// Exposure time, s (default: the survey's).
    #[arg(long)]
    exptime_s: Option<f64>,
    /// Pixel scale, arcsec/px (default: the survey's).
    #[arg(long)]
    pixel_scale_arcsec: Option<f64>,
    /// Survey profile supplying the defaults (ps1 or lsst).
    #[arg(long, default_value = "ps1")]
    survey: String,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

fn parse_type(s: &str) -> Result<SpectralType, String> {
    s.parse()
}

fn emit<T: Serialize>(json: bool, value: &T, text: impl FnOnce() -> String) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(value)?);
    } else {
        print!("{}", text());
    }
    Ok(())
}

pub fn run(c: PhysicsCommand) -> anyhow::Result<()> {
    match c {
        PhysicsCommand::Hill(a) => {
            let h = hill_angle(a.diameter_km, a.spectral_type, a.a_au)?;
            emit(a.json, &h, || {
                format!(
                    "{:?}-type, d = {} km, ρ = {} g/cm³ → m = {:.3e} kg\n\
                     a = {} au: Hill radius {:.0} km\n\
                     at opposition (Δ = {} au): r_H subtends {:.2}″, 0.5 r_H {:.2}″\n",
                    h.spectral_type,
                    h.diameter_km,
                    h.density_g_cm3,
                    h.mass_kg,
                    h.a_au,
                    h.hill_radius_km,
                    h.opposition_delta_au,
                    h.hill_angle_arcsec,
                    h.half_hill_angle_arcsec
                )
            })
        }
        PhysicsCommand::Vmag(a) => {
            let albedo = a.spectral_type.albedo();
            let v = apparent_vmag(a.diameter_km, albedo, a.r_au, a.delta_au, &CERES)?;
            #[derive(Serialize)]
            struct Out {
                diameter_km: f64,
                spectral_type: SpectralType,
                albedo: f64,
                r_au: f64,
                delta_au: f64,
                vmag: f64,
                reference: &'static str,
                reference_h_mag: f64,
                reference_diameter_km: f64,
                reference_albedo: f64,
            }
            let out = Out {
                diameter_km: a.diameter_km,
                spectral_type: a.spectral_type,
                albedo,
                r_au: a.r_au,
                delta_au: a.delta_au,
                vmag: v,
                reference: "1 Ceres (JPL SBDB)",
                reference_h_mag: CERES.h_mag,
                reference_diameter_km: CERES.diameter_km,
                reference_albedo: CERES.albedo,
            };
            emit(a.json, &out, || {
                format!(
                    "{:?}-type, d = {} km, p_V = {}: V = {:.2} at r = {} au, Δ = {} au \
                     (zero phase; relative to Ceres H = {}, d = {} km, p_V = {})\n",
                    a.spectral_type,
                    a.diameter_km,
                    albedo,
                    v,
                    a.r_au,
                    a.delta_au,
                    CERES.h_mag,
                    CERES.diameter_km,
                    CERES.albedo
                )
            })
        }
        PhysicsCommand::Trail(a) => {
            let survey = Survey::by_name(&a.survey)?;
            let t = opposition_trail(
                a.a_au,
                a.exptime_s.unwrap_or(survey.exptime_s),
                a.pixel_scale_arcsec.unwrap_or(survey.pixel_scale_arcsec),
            )?;
            emit(a.json, &t, || {
                format!(
                    "a = {} au at opposition: {:.2}″/hr; in {} s at {}″/px the trail is \
                     {:.3}″ = {:.2} px\n",
                    t.a_au,
                    t.rate_arcsec_per_hr,
                    t.exptime_s,
                    t.pixel_scale_arcsec,
                    t.trail_arcsec,
                    t.trail_px
                )
            })
        }
    }
}
