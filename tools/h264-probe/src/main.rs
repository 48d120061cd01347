//! H.264 (OpenH264) against JPEG (libjpeg-turbo, as zson records frames) on the same frames:
//! bytes and encoding time a frame, and PSNR against the frame as rendered. Each episode is its
//! own stream, starting with an intra frame, as each episode is its own recording.

use std::time::Instant;

use openh264::OpenH264API;
use openh264::decoder::Decoder;
use openh264::encoder::{Complexity, Encoder, EncoderConfig, RateControlMode, UsageType};
use openh264::formats::{RgbSliceU8, YUVBuffer, YUVSource};

/// Frames of one episode, and their size.
struct Episodes {
    episodes: Vec<Vec<Vec<u8>>>,
    width: usize,
    height: usize,
}

fn read(path: &str) -> Result<Episodes, String> {
    let data = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
    let word = |i: usize| -> Result<u32, String> {
        data.get(i..i + 4)
            .and_then(|b| b.try_into().ok())
            .map(u32::from_le_bytes)
            .ok_or_else(|| format!("{path}: cut short at byte {i}"))
    };
    let (mut episodes, mut width, mut height) = (Vec::<Vec<Vec<u8>>>::new(), 0, 0);
    let (mut i, mut last) = (0, None);
    while i < data.len() {
        let ep = word(i)?;
        (width, height) = (word(i + 4)? as usize, word(i + 8)? as usize);
        let n = width * height * 3;
        let px = data
            .get(i + 12..i + 12 + n)
            .ok_or_else(|| format!("{path}: frame at byte {i} cut short"))?;
        i += 12 + n;
        if last != Some(ep) {
            episodes.push(Vec::new());
            last = Some(ep);
        }
        if let Some(e) = episodes.last_mut() {
            e.push(px.to_vec());
        }
    }
    Ok(Episodes {
        episodes,
        width,
        height,
    })
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let se: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum();
    10.0 * (255.0f64.powi(2) / (se / a.len() as f64)).log10()
}

fn jpeg(e: &Episodes, quality: i32) -> Result<(usize, f64, f64), turbojpeg::Error> {
    let (w, h) = (e.width, e.height);
    let start = Instant::now();
    let mut encoded = Vec::new();
    for f in e.episodes.iter().flatten() {
        let img = turbojpeg::Image {
            pixels: f.as_slice(),
            width: w,
            pitch: w * 3,
            height: h,
            format: turbojpeg::PixelFormat::RGB,
        };
        encoded.push(turbojpeg::compress(
            img,
            quality,
            turbojpeg::Subsamp::Sub2x2,
        )?);
    }
    let seconds = start.elapsed().as_secs_f64();
    let mut db = 0.0;
    for (f, j) in e.episodes.iter().flatten().zip(&encoded) {
        db += psnr(
            f,
            &turbojpeg::decompress(j, turbojpeg::PixelFormat::RGB)?.pixels,
        );
    }
    let bytes = encoded.iter().map(|j| j.len()).sum();
    Ok((bytes, seconds, db / encoded.len() as f64))
}

fn h264(
    e: &Episodes,
    complexity: Complexity,
    rate: RateControlMode,
) -> Result<(usize, f64, f64), openh264::Error> {
    let (w, h) = (e.width, e.height);
    let start = Instant::now();
    let mut streams = Vec::new();
    for ep in &e.episodes {
        let config = EncoderConfig::new()
            .usage_type(UsageType::CameraVideoRealTime)
            .rate_control_mode(rate)
            .complexity(complexity);
        let mut enc = Encoder::with_api_config(OpenH264API::from_source(), config)?;
        let mut s = Vec::new();
        for f in ep {
            let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(f, (w, h)));
            s.push(enc.encode(&yuv)?.to_vec());
        }
        streams.push(s);
    }
    let seconds = start.elapsed().as_secs_f64();
    let (mut db, mut n) = (0.0, 0);
    for (ep, s) in e.episodes.iter().zip(&streams) {
        let mut dec = Decoder::new()?;
        for (f, b) in ep.iter().zip(s) {
            if let Some(y) = dec.decode(b)? {
                let (dw, dh) = y.dimensions();
                let mut rgb = vec![0u8; dw * dh * 3];
                y.write_rgb8(&mut rgb);
                db += psnr(f, &rgb);
                n += 1;
            }
        }
    }
    let bytes = streams.iter().flatten().map(Vec::len).sum();
    Ok((bytes, seconds, db / f64::from(n.max(1))))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: h264-probe FRAMES (written by extract.py)")?;
    let e = read(&path)?;
    let n: usize = e.episodes.iter().map(Vec::len).sum();
    if n == 0 {
        return Err(format!("{path}: no frames").into());
    }
    println!(
        "{path}: {} episodes, {n} frames of {}×{}",
        e.episodes.len(),
        e.width,
        e.height
    );
    let row = |name: &str, (bytes, seconds, db): (usize, f64, f64)| {
        println!(
            "{name:28} {:7.2} KB/frame {:7.3} ms/frame  PSNR {db:.2} dB",
            bytes as f64 / n as f64 / 1000.0,
            seconds * 1000.0 / n as f64
        );
    };
    for q in [85, 75] {
        row(&format!("JPEG q{q} (4:2:0)"), jpeg(&e, q)?);
    }
    // OpenH264's default rate control (quality, at its default bit rate), and rate control off
    // (its default quantizer for every frame).
    for rate in [RateControlMode::Quality, RateControlMode::Off] {
        for c in [Complexity::Low, Complexity::Medium] {
            row(&format!("H.264 {rate:?} {c:?}"), h264(&e, c, rate)?);
        }
    }
    Ok(())
}
