//! Ultralytics YOLO segmentation models, the model-independent half: the model's metadata,
//! letterboxing, and decoding of the two outputs (boxes, class scores and mask coefficients;
//! prototype masks) into detections with masks in image pixels. Written here because no crate
//! decodes ultralytics' segmentation head; the layout is ultralytics' ONNX export:
//!
//! - input `[1, 3, H, W]`, RGB in 0..1, the image letterboxed (scaled to fit, centred, padded
//!   with grey 114);
//! - output 0 `[1, 4 + classes + 32, anchors]`: box centre x, y, width, height (input pixels),
//!   one sigmoid score per class, 32 mask coefficients;
//! - output 1 `[1, 32, H / 4, W / 4]`: the prototype masks.

use thiserror::Error;

use crate::camera::PixelBox;

/// A model that does not look like an ultralytics segmentation export.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelFormatError {
    /// A metadata entry is missing or unreadable.
    #[error("model metadata `{key}`: {problem}")]
    Metadata {
        /// The key.
        key: &'static str,
        /// What was wrong.
        problem: String,
    },
    /// An output tensor has the wrong shape.
    #[error("output {output} has shape {shape:?}; expected {expected}")]
    Shape {
        /// Output index.
        output: usize,
        /// Its shape.
        shape: Vec<i64>,
        /// What was expected.
        expected: String,
    },
}

/// What the model says about itself (ultralytics writes these into the ONNX metadata).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    /// Class names, by class index.
    pub names: Vec<String>,
    /// Input height, px.
    pub input_height: u32,
    /// Input width, px.
    pub input_width: u32,
}

impl ModelInfo {
    /// Parses ultralytics' `names` (`{0: 'pepper', 1: 'peduncle'}`) and `imgsz` (`[320, 320]`).
    pub fn from_metadata(
        names: Option<&str>,
        imgsz: Option<&str>,
    ) -> Result<ModelInfo, ModelFormatError> {
        let names = parse_names(names.ok_or(ModelFormatError::Metadata {
            key: "names",
            problem: "missing".into(),
        })?)?;
        let imgsz = imgsz.ok_or(ModelFormatError::Metadata {
            key: "imgsz",
            problem: "missing".into(),
        })?;
        let sizes: Vec<u32> = imgsz
            .trim_matches(|c| c == '[' || c == ']')
            .split(',')
            .map(|v| v.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .map_err(|e| ModelFormatError::Metadata {
                key: "imgsz",
                problem: format!("{imgsz:?}: {e}"),
            })?;
        let (h, w) = match sizes.as_slice() {
            [s] => (*s, *s),
            [h, w] => (*h, *w),
            _ => {
                return Err(ModelFormatError::Metadata {
                    key: "imgsz",
                    problem: format!("{imgsz:?} is not [h, w]"),
                });
            }
        };
        if h == 0 || w == 0 || h % 32 != 0 || w % 32 != 0 {
            return Err(ModelFormatError::Metadata {
                key: "imgsz",
                problem: format!("{h}x{w} is not a positive multiple of 32"),
            });
        }
        Ok(ModelInfo {
            names,
            input_height: h,
            input_width: w,
        })
    }

    /// Index of the class called `name`.
    pub fn class(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}

/// `{0: 'pepper', 1: 'peduncle'}` -> ["pepper", "peduncle"]; indices must run 0..n.
fn parse_names(text: &str) -> Result<Vec<String>, ModelFormatError> {
    let bad = |problem: String| ModelFormatError::Metadata {
        key: "names",
        problem,
    };
    let inner = text
        .trim()
        .strip_prefix('{')
        .and_then(|t| t.strip_suffix('}'))
        .ok_or_else(|| bad(format!("{text:?} is not a dict")))?;
    let mut names = Vec::new();
    for (i, entry) in inner
        .split(',')
        .filter(|e| !e.trim().is_empty())
        .enumerate()
    {
        let (index, name) = entry
            .split_once(':')
            .ok_or_else(|| bad(format!("entry {entry:?}")))?;
        let index: usize = index
            .trim()
            .parse()
            .map_err(|_| bad(format!("index {index:?}")))?;
        if index != i {
            return Err(bad(format!(
                "class indices must run 0, 1, ...; found {index} at {i}"
            )));
        }
        names.push(
            name.trim()
                .trim_matches(|c| c == '\'' || c == '"')
                .to_string(),
        );
    }
    if names.is_empty() {
        return Err(bad("no classes".into()));
    }
    Ok(names)
}

/// How an image maps into the model input: scale, then offset by the padding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Input pixels per image pixel.
    pub scale: f64,
    /// Left padding, input px.
    pub pad_x: f64,
    /// Top padding, input px.
    pub pad_y: f64,
    /// Source image width, px.
    pub image_width: u32,
    /// Source image height, px.
    pub image_height: u32,
}

/// Grey of the padding, as ultralytics pads.
const PAD: f32 = 114.0 / 255.0;

impl Letterbox {
    /// The letterbox of a `width` x `height` image into `info`'s input.
    pub fn new(width: u32, height: u32, info: &ModelInfo) -> Letterbox {
        let scale =
            (info.input_width as f64 / width as f64).min(info.input_height as f64 / height as f64);
        let (w, h) = (
            (width as f64 * scale).round(),
            (height as f64 * scale).round(),
        );
        Letterbox {
            scale,
            pad_x: ((info.input_width as f64 - w) / 2.0).floor(),
            pad_y: ((info.input_height as f64 - h) / 2.0).floor(),
            image_width: width,
            image_height: height,
        }
    }

    /// The model input (planar RGB in 0..1, `[3, H, W]` flattened) of an RGB8 image, resampled
    /// bilinearly.
    pub fn input(&self, rgb: &[u8], info: &ModelInfo) -> Vec<f32> {
        let (iw, ih) = (info.input_width as usize, info.input_height as usize);
        let plane = iw * ih;
        let mut out = vec![PAD; 3 * plane];
        let (sw, sh) = (self.image_width as usize, self.image_height as usize);
        for y in 0..ih {
            let sy = (y as f64 + 0.5 - self.pad_y) / self.scale - 0.5;
            if sy < -0.5 || sy > sh as f64 - 0.5 {
                continue;
            }
            let y0 = sy.floor().clamp(0.0, (sh - 1) as f64) as usize;
            let y1 = (y0 + 1).min(sh - 1);
            let fy = (sy - y0 as f64).clamp(0.0, 1.0) as f32;
            for x in 0..iw {
                let sx = (x as f64 + 0.5 - self.pad_x) / self.scale - 0.5;
                if sx < -0.5 || sx > sw as f64 - 0.5 {
                    continue;
                }
                let x0 = sx.floor().clamp(0.0, (sw - 1) as f64) as usize;
                let x1 = (x0 + 1).min(sw - 1);
                let fx = (sx - x0 as f64).clamp(0.0, 1.0) as f32;
                for c in 0..3 {
                    let at = |xx: usize, yy: usize| rgb[(yy * sw + xx) * 3 + c] as f32;
                    let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
                    let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
                    out[c * plane + y * iw + x] = (top * (1.0 - fy) + bottom * fy) / 255.0;
                }
            }
        }
        out
    }

    /// An input-pixel x, y to image pixels.
    fn image_point(&self, x: f64, y: f64) -> (f64, f64) {
        ((x - self.pad_x) / self.scale, (y - self.pad_y) / self.scale)
    }
}

/// Thresholds of the decoder.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeOptions {
    /// Lowest score kept, per class (a class beyond the list uses the last entry).
    pub min_score: Vec<f32>,
    /// Boxes of one class overlapping more than this (IoU) keep only the best.
    pub nms_iou: f32,
    /// Most detections kept.
    pub max_detections: usize,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        DecodeOptions {
            min_score: vec![0.25],
            nms_iou: 0.7,
            max_detections: 100,
        }
    }
}

/// A binary mask over a box of the image. Serialised run-length encoded (see [`MaskRuns`]).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(into = "MaskRuns", try_from = "MaskRuns")]
pub struct Mask {
    /// Where the mask lies in the image.
    pub region: PixelBox,
    /// One byte per pixel of `region`, row-major: 1 inside, 0 outside.
    pub data: Vec<u8>,
}

impl Mask {
    /// Whether image pixel (x, y) is inside the mask.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        let r = &self.region;
        x >= r.x0
            && x < r.x1
            && y >= r.y0
            && y < r.y1
            && self.data[((y - r.y0) * r.width() + (x - r.x0)) as usize] != 0
    }

    /// Number of pixels inside.
    pub fn area(&self) -> usize {
        self.data.iter().filter(|v| **v != 0).count()
    }

    /// Image pixels inside, as (x, y).
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let r = self.region;
        self.data
            .iter()
            .enumerate()
            .filter(|(_, v)| **v != 0)
            .map(move |(i, _)| (r.x0 + i as u32 % r.width(), r.y0 + i as u32 / r.width()))
    }
}

/// A [`Mask`] as it is written: its region and the lengths of alternating runs of outside and
/// inside pixels in row-major order, starting with outside (COCO's uncompressed RLE).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MaskRuns {
    /// Where the mask lies in the image.
    pub region: PixelBox,
    /// Run lengths, outside first.
    pub runs: Vec<u32>,
}

impl From<Mask> for MaskRuns {
    fn from(mask: Mask) -> MaskRuns {
        let mut runs = Vec::new();
        let (mut inside, mut length) = (false, 0u32);
        for &v in &mask.data {
            if (v != 0) != inside {
                runs.push(length);
                inside = !inside;
                length = 0;
            }
            length += 1;
        }
        runs.push(length);
        MaskRuns {
            region: mask.region,
            runs,
        }
    }
}

/// Mask runs that are no mask (a damaged or hostile recording).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MaskRunsError {
    /// The region ends before it starts.
    #[error("a mask region that ends before it starts: {0:?}")]
    Region(PixelBox),
    /// The run lengths do not add up to the region's pixels.
    #[error("mask runs cover {covered} pixels of a {size}-pixel region")]
    Coverage {
        /// Pixels the runs add up to.
        covered: usize,
        /// Pixels of the region.
        size: usize,
    },
}

impl TryFrom<MaskRuns> for Mask {
    type Error = MaskRunsError;

    fn try_from(runs: MaskRuns) -> Result<Mask, MaskRunsError> {
        let r = runs.region;
        let (Some(width), Some(height)) = (r.x1.checked_sub(r.x0), r.y1.checked_sub(r.y0)) else {
            return Err(MaskRunsError::Region(r));
        };
        let size = width as usize * height as usize;
        let covered: usize = runs.runs.iter().map(|&r| r as usize).sum();
        if covered != size {
            return Err(MaskRunsError::Coverage { covered, size });
        }
        let mut data = Vec::with_capacity(size);
        for (i, &run) in runs.runs.iter().enumerate() {
            data.extend(std::iter::repeat_n((i % 2) as u8, run as usize));
        }
        Ok(Mask {
            region: runs.region,
            data,
        })
    }
}

/// One detected instance.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Detection {
    /// Class index (see [`ModelInfo::names`]).
    pub class: usize,
    /// Score in 0..1.
    pub score: f32,
    /// Box in image pixels: x0, y0, x1, y1 (continuous coordinates, pixel edges).
    pub bbox: [f32; 4],
    /// The instance mask.
    pub mask: Mask,
}

/// Mask coefficients per detection.
const COEFFICIENTS: usize = 32;

fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let area = |r: &[f32; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    inter / (area(a) + area(b) - inter).max(1e-9)
}

/// Decodes both outputs (shapes as given by the runtime) into detections in image pixels, best
/// first.
pub fn decode(
    info: &ModelInfo,
    letterbox: &Letterbox,
    (head_shape, head): (&[i64], &[f32]),
    (proto_shape, protos): (&[i64], &[f32]),
    options: &DecodeOptions,
) -> Result<Vec<Detection>, ModelFormatError> {
    let classes = info.names.len();
    let rows = 4 + classes + COEFFICIENTS;
    let [1, r, anchors] = *head_shape else {
        return Err(ModelFormatError::Shape {
            output: 0,
            shape: head_shape.to_vec(),
            expected: format!("[1, {rows}, anchors]"),
        });
    };
    if r as usize != rows || head.len() != rows * anchors as usize {
        return Err(ModelFormatError::Shape {
            output: 0,
            shape: head_shape.to_vec(),
            expected: format!("[1, {rows}, anchors] for {classes} classes"),
        });
    }
    let (ph, pw) = (info.input_height as i64 / 4, info.input_width as i64 / 4);
    if proto_shape != [1, COEFFICIENTS as i64, ph, pw]
        || protos.len() != COEFFICIENTS * (ph * pw) as usize
    {
        return Err(ModelFormatError::Shape {
            output: 1,
            shape: proto_shape.to_vec(),
            expected: format!("[1, 32, {ph}, {pw}]"),
        });
    }
    let anchors = anchors as usize;
    let at = |row: usize, a: usize| head[row * anchors + a];

    // Per anchor, the best of the classes over their own thresholds: a class left out (an
    // infinite threshold) or under its threshold never hides another one at the same anchor
    // (a peduncle under a stronger stem score, when only peduncles are asked for).
    let threshold = |class: usize| {
        *options
            .min_score
            .get(class)
            .or(options.min_score.last())
            .unwrap_or(&0.25)
    };
    let mut candidates: Vec<(usize, f32, [f32; 4], usize)> = Vec::new();
    for a in 0..anchors {
        let best = (0..classes)
            .map(|c| (c, at(4 + c, a)))
            .filter(|&(c, score)| !score.is_nan() && score >= threshold(c))
            .fold(None, |best: Option<(usize, f32)>, c| match best {
                Some(b) if b.1 >= c.1 => Some(b),
                _ => Some(c),
            });
        let Some((class, score)) = best else {
            continue;
        };
        let (cx, cy, w, h) = (at(0, a), at(1, a), at(2, a), at(3, a));
        candidates.push((
            class,
            score,
            [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0],
            a,
        ));
    }
    candidates.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut kept: Vec<(usize, f32, [f32; 4], usize)> = Vec::new();
    for c in candidates {
        if kept.len() >= options.max_detections {
            break;
        }
        if kept
            .iter()
            .all(|k| k.0 != c.0 || iou(&k.2, &c.2) <= options.nms_iou)
        {
            kept.push(c);
        }
    }

    let mut detections = Vec::with_capacity(kept.len());
    for (class, score, input_box, anchor) in kept {
        let coefficients: Vec<f32> = (0..COEFFICIENTS)
            .map(|k| at(4 + classes + k, anchor))
            .collect();
        let (x0, y0) = letterbox.image_point(input_box[0] as f64, input_box[1] as f64);
        let (x1, y1) = letterbox.image_point(input_box[2] as f64, input_box[3] as f64);
        let (iw, ih) = (letterbox.image_width as f64, letterbox.image_height as f64);
        let bbox = [
            x0.clamp(0.0, iw) as f32,
            y0.clamp(0.0, ih) as f32,
            x1.clamp(0.0, iw) as f32,
            y1.clamp(0.0, ih) as f32,
        ];
        let region = PixelBox {
            x0: bbox[0].floor() as u32,
            y0: bbox[1].floor() as u32,
            x1: (bbox[2].ceil() as u32).min(letterbox.image_width),
            y1: (bbox[3].ceil() as u32).min(letterbox.image_height),
        };
        if region.x1 <= region.x0 || region.y1 <= region.y0 {
            continue;
        }
        let mask = instance_mask(
            protos,
            (pw as usize, ph as usize),
            &coefficients,
            letterbox,
            region,
        );
        detections.push(Detection {
            class,
            score,
            bbox,
            mask,
        });
    }
    Ok(detections)
}

/// The mask of one instance over `region` (image px): each pixel samples the prototype
/// combination bilinearly at its input position; inside where the logit is above 0 (sigmoid 0.5).
fn instance_mask(
    protos: &[f32],
    (pw, ph): (usize, usize),
    coefficients: &[f32],
    letterbox: &Letterbox,
    region: PixelBox,
) -> Mask {
    // The logit map only where the region lands, with a one-cell margin for interpolation.
    let to_proto = |v: f64, pad: f64| (v * letterbox.scale + pad) / 4.0;
    let gx0 = (to_proto(region.x0 as f64, letterbox.pad_x).floor() as isize - 1)
        .clamp(0, pw as isize - 1) as usize;
    let gy0 = (to_proto(region.y0 as f64, letterbox.pad_y).floor() as isize - 1)
        .clamp(0, ph as isize - 1) as usize;
    let gx1 = (to_proto(region.x1 as f64, letterbox.pad_x).ceil() as usize + 1).min(pw - 1);
    let gy1 = (to_proto(region.y1 as f64, letterbox.pad_y).ceil() as usize + 1).min(ph - 1);
    let (gw, gh) = (gx1 - gx0 + 1, gy1 - gy0 + 1);
    let mut logits = vec![0f32; gw * gh];
    for (k, c) in coefficients.iter().enumerate() {
        let plane = &protos[k * pw * ph..(k + 1) * pw * ph];
        for y in 0..gh {
            let row = &plane[(gy0 + y) * pw + gx0..(gy0 + y) * pw + gx0 + gw];
            for (l, p) in logits[y * gw..(y + 1) * gw].iter_mut().zip(row) {
                *l += c * p;
            }
        }
    }
    let mut data = vec![0u8; (region.width() * region.height()) as usize];
    for y in region.y0..region.y1 {
        let py = (to_proto(y as f64 + 0.5, letterbox.pad_y) - 0.5 - gy0 as f64)
            .clamp(0.0, (gh - 1) as f64);
        let (y0, fy) = (py.floor() as usize, (py - py.floor()) as f32);
        let y1 = (y0 + 1).min(gh - 1);
        for x in region.x0..region.x1 {
            let px = (to_proto(x as f64 + 0.5, letterbox.pad_x) - 0.5 - gx0 as f64)
                .clamp(0.0, (gw - 1) as f64);
            let (x0, fx) = (px.floor() as usize, (px - px.floor()) as f32);
            let x1 = (x0 + 1).min(gw - 1);
            let top = logits[y0 * gw + x0] * (1.0 - fx) + logits[y0 * gw + x1] * fx;
            let bottom = logits[y1 * gw + x0] * (1.0 - fx) + logits[y1 * gw + x1] * fx;
            if top * (1.0 - fy) + bottom * fy > 0.0 {
                data[((y - region.y0) * region.width() + (x - region.x0)) as usize] = 1;
            }
        }
    }
    Mask { region, data }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn region(x0: u32, y0: u32, x1: u32, y1: u32) -> PixelBox {
        PixelBox { x0, y0, x1, y1 }
    }

    #[test]
    fn mask_runs_read_back_and_damaged_ones_say_what_is_wrong() {
        let mask = Mask {
            region: region(2, 3, 5, 5),
            data: vec![0, 1, 1, 1, 0, 0],
        };
        let written = serde_json::to_string(&mask).unwrap();
        assert_eq!(serde_json::from_str::<Mask>(&written).unwrap(), mask);
        let short = MaskRuns {
            region: region(2, 3, 5, 5),
            runs: vec![1, 3],
        };
        assert_eq!(
            Mask::try_from(short),
            Err(MaskRunsError::Coverage {
                covered: 4,
                size: 6
            })
        );
        let backwards = MaskRuns {
            region: region(5, 3, 2, 5),
            runs: vec![6],
        };
        assert_eq!(
            Mask::try_from(backwards),
            Err(MaskRunsError::Region(region(5, 3, 2, 5)))
        );
    }
}
