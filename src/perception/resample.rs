//! Image resampling that reproduces the models' Python preprocessing exactly: Pillow's
//! `Image.resize` on RGB bytes, torchvision's antialiased `Resize` on float tensors, torch's
//! `F.interpolate(mode="bilinear")` for mask logits, and `ToTensor` + `Normalize`.
//!
//! Each kernel computes its weights once per call; the passes are tight loops over rows.

use crate::geometry::image::RgbImage;
use std::ops::Range;

/// Why a resample was refused.
#[derive(Debug, thiserror::Error)]
pub enum ResampleError {
    #[error("{what} has a zero size ({width}x{height}, {channels} channels)")]
    ZeroSize {
        what: &'static str,
        width: usize,
        height: usize,
        channels: usize,
    },
    #[error("{what} of {width}x{height} with {channels} channels is too large to address")]
    TooLarge {
        what: &'static str,
        width: usize,
        height: usize,
        channels: usize,
    },
    #[error("{what} has {found} values, expected {expected}")]
    Length {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error(
        "window x {}..{}, y {}..{} is empty or leaves the {width}x{height} output",
        xs.start, xs.end, ys.start, ys.end
    )]
    Window {
        xs: Range<u32>,
        ys: Range<u32>,
        width: usize,
        height: usize,
    },
    #[error("std of channel {channel} is {value}; it must be finite and non-zero")]
    BadStd { channel: usize, value: f32 },
    #[error("mean of channel {channel} is {value}; it must be finite")]
    BadMean { channel: usize, value: f32 },
}

/// Pillow's resampling filters that the models' preprocessing uses (`Image.Resampling`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Filter {
    /// `BILINEAR`: the triangle filter, support 1.
    Bilinear,
    /// `BICUBIC`: Keys' cubic convolution with a = -0.5, support 2.
    Bicubic,
}

impl Filter {
    fn support(self) -> f64 {
        match self {
            Self::Bilinear => 1.0,
            Self::Bicubic => 2.0,
        }
    }

    /// `bilinear_filter` / `bicubic_filter` of Resample.c, operation for operation.
    fn eval(self, x: f64) -> f64 {
        const A: f64 = -0.5;
        let x = x.abs();
        match self {
            Self::Bilinear if x < 1.0 => 1.0 - x,
            Self::Bicubic if x < 1.0 => ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0,
            Self::Bicubic if x < 2.0 => (((x - 5.0) * x + 8.0) * x - 4.0) * A,
            _ => 0.0,
        }
    }
}

/// Which Pillow's pass order to reproduce. The 8-bit passes round to bytes in between, so the
/// order changes results by a level here and there.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PassOrder {
    /// Pillow >= 13 (python-pillow/Pillow#9549): the vertical pass runs first when the height
    /// shrinks by more than twice as much as the width (`horizontal_first` in
    /// `ImagingResampleInner`), e.g. a tall crop resized to a square.
    #[default]
    Pillow13,
    /// Pillow <= 12: always the horizontal pass first.
    Pillow12,
}

/// One output sample's window: input indices `start..start + len`, with weights
/// `weights[at..at + len]`.
#[derive(Clone, Copy, Debug)]
struct Window {
    start: usize,
    len: usize,
    at: usize,
}

/// The windows and weights of one axis, computed once per call.
#[derive(Debug)]
struct Taps<W> {
    windows: Vec<Window>,
    weights: Vec<W>,
}

impl<W: Copy> Taps<W> {
    fn with_capacity(outputs: usize, per_output: usize) -> Self {
        Self {
            windows: Vec::with_capacity(outputs),
            weights: Vec::with_capacity(outputs * per_output),
        }
    }

    /// Closes the window of input `start..` whose weights were pushed from index `at` on.
    fn close(&mut self, start: usize, at: usize) {
        let len = self.weights.len() - at;
        self.windows.push(Window { start, len, at });
    }

    fn iter(&self) -> impl Iterator<Item = (usize, &[W])> + '_ {
        self.windows
            .iter()
            .map(|w| (w.start, &self.weights[w.at..w.at + w.len]))
    }

    /// The input indices any window reads (Pillow's `ybox_first..ybox_last`), so a first
    /// horizontal pass only makes the rows the vertical pass needs.
    fn span(&self) -> Range<usize> {
        let start = self.windows.iter().map(|w| w.start).min().unwrap_or(0);
        let end = self
            .windows
            .iter()
            .map(|w| w.start + w.len)
            .max()
            .unwrap_or(0);
        start..end.max(start)
    }

    /// The same taps over an input that starts at index `base` (no window reads before it).
    fn shifted(mut self, base: usize) -> Self {
        self.windows.iter_mut().for_each(|w| w.start -= base);
        self
    }

    fn map<V>(self, f: impl Fn(W) -> V) -> Taps<V> {
        Taps {
            windows: self.windows,
            weights: self.weights.into_iter().map(f).collect(),
        }
    }
}

/// Pillow's `precompute_coeffs` (libImaging/Resample.c) for a box of the whole axis, for the
/// outputs `outputs` of `out_size` (each window depends only on its own index): support =
/// filter support * max(scale, 1), centre = (i + 0.5) * scale, bounds rounded by truncating
/// `centre -/+ support + 0.5`, weights normalised to sum 1, all in f64 as the C does.
fn pillow_taps(
    in_size: usize,
    out_size: usize,
    outputs: Range<usize>,
    filter: Filter,
) -> Taps<f64> {
    // `(double)(in1 - in0) / outSize` with the box edges as C floats.
    let scale = f64::from(in_size as f32) / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = filter.support() * filterscale;
    let inv_filterscale = 1.0 / filterscale;
    let mut taps = Taps::with_capacity(outputs.len(), 2 * support.ceil() as usize + 1);
    for xx in outputs {
        let center = (xx as f64 + 0.5) * scale;
        // C's `(int)` truncates toward zero, as `as` does.
        let start = ((center - support + 0.5) as i64).max(0);
        let end = ((center + support + 0.5) as i64).min(in_size as i64);
        let len = (end - start).max(0) as usize;
        let at = taps.weights.len();
        let mut ww = 0.0;
        for x in 0..len {
            let w = filter.eval(((x as i64 + start) as f64 - center + 0.5) * inv_filterscale);
            taps.weights.push(w);
            ww += w;
        }
        if ww != 0.0 {
            taps.weights[at..].iter_mut().for_each(|w| *w /= ww);
        }
        taps.close(start as usize, at);
    }
    taps
}

/// Pillow's `PRECISION_BITS`: 32 bits less 8 for the value and 2 for the filters' overshoot.
const PRECISION_BITS: u32 = 32 - 8 - 2;
/// The rounding term every 8-bit sum starts from (`1 << (PRECISION_BITS - 1)`).
const HALF: i32 = 1 << (PRECISION_BITS - 1);

/// A fixed-point weight `k` of `normalize_coeffs_8bpc` as `hi * 2^16 + lo`, both halves 16-bit:
/// a byte times either is a 16-bit multiply, which SSE2 has (it has no 32-bit one).
#[derive(Clone, Copy, Debug)]
struct Fixed {
    lo: i16,
    hi: i16,
}

impl Fixed {
    /// `normalize_coeffs_8bpc`: the weight as fixed point, rounded half away from zero.
    fn new(k: f64) -> Self {
        let one = f64::from(1u32 << PRECISION_BITS);
        let k = if k < 0.0 {
            (-0.5 + k * one) as i32
        } else {
            (0.5 + k * one) as i32
        };
        // The low 16 bits as a signed value; the rest is a multiple of 2^16, |k| < 2^23.
        let lo = k as i16;
        let hi = ((k - i32::from(lo)) >> 16) as i16;
        Self { lo, hi }
    }

    fn get(self) -> i32 {
        (i32::from(self.hi) << 16) + i32::from(self.lo)
    }
}

/// `clip8`: drop the fraction, clamp to a byte (Pillow's lookup table covers -640..639, and
/// an i32 shifted by 22 lies in -512..511).
fn clip8(acc: i32) -> u8 {
    (acc >> PRECISION_BITS).clamp(0, 255) as u8
}

/// Bytes per block of [`vertical_u8`]: its sums stay in registers across the taps.
const U8_LANES: usize = 16;

/// One block of `N` outputs of [`vertical_u8`], from `rows` (input row `j` at `j * stride`)
/// at offset `x`. Pillow's sum `HALF + sum(v * k)` is formed as `(HALF + sum(v * lo)) +
/// (sum(v * hi) << 16)`: integer sums are exact in any order, the low sum fits an i32, and
/// only the high sum's low 16 bits survive the shift, so it may wrap in an i16.
#[inline(always)]
fn vertical_block_u8<const N: usize>(
    rows: &[u8],
    x: usize,
    stride: usize,
    k: &[Fixed],
    out: &mut [u8],
) {
    let mut lo = [HALF; N];
    let mut hi = [0i16; N];
    for (j, w) in k.iter().enumerate() {
        let row = &rows[j * stride + x..j * stride + x + N];
        for ((l, h), &v) in lo.iter_mut().zip(&mut hi).zip(row) {
            let v = i16::from(v);
            *l = l.wrapping_add(i32::from(v) * i32::from(w.lo));
            *h = h.wrapping_add(v.wrapping_mul(w.hi));
        }
    }
    for ((o, &l), &h) in out.iter_mut().zip(&lo).zip(&hi) {
        *o = clip8(l.wrapping_add(i32::from(h) << 16));
    }
}

/// `ImagingResampleVertical_8bpc`: `src` holds input rows `row_base..`, `stride` bytes apart;
/// output row `i` is made of the bytes `cols` of the rows window `i` reads. Sums wrap as C's
/// `int` would, but never need to: bicubic's positive weights sum to at most 1.14 * 2^22, so
/// |sum| < 255 * 1.14 * 2^22 + 2^21 < 0.6 * 2^31. Blocks overlap at a row's end rather than
/// leaving a tail (an output is the same whichever block makes it).
fn vertical_u8(
    src: &[u8],
    stride: usize,
    cols: Range<usize>,
    row_base: usize,
    taps: &Taps<Fixed>,
    dst: &mut [u8],
) {
    let n = cols.len();
    if n == 0 {
        return;
    }
    for ((start, k), out) in taps.iter().zip(dst.chunks_exact_mut(n)) {
        let rows = &src[(start - row_base) * stride + cols.start..];
        if n < U8_LANES {
            for (x, o) in out.iter_mut().enumerate() {
                let sum = k.iter().enumerate().fold(HALF, |acc, (j, w)| {
                    acc.wrapping_add(i32::from(rows[j * stride + x]).wrapping_mul(w.get()))
                });
                *o = clip8(sum);
            }
            continue;
        }
        let mut x = 0;
        while x < n {
            let x0 = x.min(n - U8_LANES);
            vertical_block_u8::<U8_LANES>(rows, x0, stride, k, &mut out[x0..x0 + U8_LANES]);
            x = x0 + U8_LANES;
        }
    }
}

/// `width * height * channels`, refusing zero sizes and sizes that overflow.
fn shape_len(
    what: &'static str,
    width: usize,
    height: usize,
    channels: usize,
) -> Result<usize, ResampleError> {
    if width == 0 || height == 0 || channels == 0 {
        return Err(ResampleError::ZeroSize {
            what,
            width,
            height,
            channels,
        });
    }
    let len = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels));
    len.ok_or(ResampleError::TooLarge {
        what,
        width,
        height,
        channels,
    })
}

/// [`shape_len`], and that `found` values are that many.
fn check_shape(
    what: &'static str,
    width: usize,
    height: usize,
    channels: usize,
    found: usize,
) -> Result<(), ResampleError> {
    let expected = shape_len(what, width, height, channels)?;
    if expected == found {
        Ok(())
    } else {
        Err(ResampleError::Length {
            what,
            expected,
            found,
        })
    }
}

/// `Image.resize((out_w, out_h), filter)` of an RGB image as the current Pillow (>= 13) gives
/// it, byte for byte; see [`resize_u8_pil_ordered`].
pub fn resize_u8_pil(
    img: &RgbImage,
    out_w: u32,
    out_h: u32,
    filter: Filter,
) -> Result<RgbImage, ResampleError> {
    resize_u8_pil_ordered(img, out_w, out_h, filter, PassOrder::Pillow13)
}

/// Pillow's `Image.resize` of an RGB image (`ImagingResampleInner` with the whole image as the
/// box, `reducing_gap=None`), byte for byte, for the Pillow whose pass order `order` names.
///
/// As Pillow: a pass whose size does not change is skipped (same size in and out is a copy);
/// when the horizontal pass runs first it makes only the rows the vertical pass reads; each
/// pass rounds to bytes with 22-bit fixed-point weights (`normalize_coeffs_8bpc`).
pub fn resize_u8_pil_ordered(
    img: &RgbImage,
    out_w: u32,
    out_h: u32,
    filter: Filter,
    order: PassOrder,
) -> Result<RgbImage, ResampleError> {
    resize_u8(img, out_w, out_h, filter, order, 0..out_w, 0..out_h)
}

/// The pixels `xs` x `ys` of [`resize_u8_pil`]`(img, out_w, out_h, filter)`, byte for byte, at
/// the cost of the window only: each output pixel depends only on its own weights, so a
/// resize followed by a crop (CLIP's `Resize` + `CenterCrop`) need not make what is cut away.
/// The pass order is still chosen from the whole sizes, as Pillow does.
pub fn resize_u8_pil_window(
    img: &RgbImage,
    (out_w, out_h): (u32, u32),
    filter: Filter,
    xs: Range<u32>,
    ys: Range<u32>,
) -> Result<RgbImage, ResampleError> {
    resize_u8(img, out_w, out_h, filter, PassOrder::Pillow13, xs, ys)
}

fn resize_u8(
    img: &RgbImage,
    out_w: u32,
    out_h: u32,
    filter: Filter,
    order: PassOrder,
    xs: Range<u32>,
    ys: Range<u32>,
) -> Result<RgbImage, ResampleError> {
    let (in_w, in_h) = (img.width as usize, img.height as usize);
    let (ow, oh) = (out_w as usize, out_h as usize);
    check_shape("input image", in_w, in_h, 3, img.data.len())?;
    shape_len("output image", ow, oh, 3)?;
    if xs.start >= xs.end || ys.start >= ys.end || xs.end > out_w || ys.end > out_h {
        return Err(ResampleError::Window {
            xs,
            ys,
            width: ow,
            height: oh,
        });
    }
    let (xs, ys) = (
        xs.start as usize..xs.end as usize,
        ys.start as usize..ys.end as usize,
    );
    let (ww, wh) = (xs.len(), ys.len());
    let horizontal_first = match order {
        PassOrder::Pillow12 => true,
        PassOrder::Pillow13 => {
            let (dh, dw) = (in_h as i64 - oh as i64, in_w as i64 - ow as i64);
            !(dh > 0 && dh > dw * 2)
        }
    };
    let fixed = |n_in, n_out, outs| pillow_taps(n_in, n_out, outs, filter).map(Fixed::new);
    let htaps = (ow != in_w).then(|| fixed(in_w, ow, xs.clone()));
    let vtaps = (oh != in_h).then(|| fixed(in_h, oh, ys.clone()));
    // `ImagingResampleHorizontal_8bpc`, for 3 bands, over `src_w`-pixel rows.
    let horizontal = |src: &[u8], src_w, rows, h: &Taps<Fixed>, dst: &mut [u8]| {
        horizontal_by_strips::<u8, Fixed, 3, 16>(src, src_w, rows, h, vertical_u8, dst);
    };
    let stride = in_w * 3;
    let mut out = vec![0u8; ww * wh * 3];
    match (htaps, vtaps) {
        (None, None) => {
            for (v, o) in ys.zip(out.chunks_exact_mut(ww * 3)) {
                o.copy_from_slice(&img.data[v * stride + xs.start * 3..v * stride + xs.end * 3]);
            }
        }
        (Some(h), None) => {
            horizontal(&img.data, in_w, ys, &h, &mut out);
        }
        (None, Some(v)) => {
            vertical_u8(&img.data, stride, xs.start * 3..xs.end * 3, 0, &v, &mut out);
        }
        (Some(h), Some(v)) if horizontal_first => {
            let rows = v.span();
            let mut tmp = vec![0u8; ww * rows.len() * 3];
            horizontal(&img.data, in_w, rows.clone(), &h, &mut tmp);
            vertical_u8(&tmp, ww * 3, 0..ww * 3, rows.start, &v, &mut out);
        }
        (Some(h), Some(v)) => {
            let cols = h.span();
            let mut tmp = vec![0u8; cols.len() * wh * 3];
            vertical_u8(
                &img.data,
                stride,
                cols.start * 3..cols.end * 3,
                0,
                &v,
                &mut tmp,
            );
            let h = h.shifted(cols.start);
            horizontal(&tmp, cols.len(), 0..wh, &h, &mut out);
        }
    }
    Ok(RgbImage {
        width: ww as u32,
        height: wh as u32,
        data: out,
    })
}

/// aten's `HelperInterpLinear::aa_filter`: the float argument, the result `1.0 - x` formed in
/// double and returned as float.
fn aa_bilinear(x: f32) -> f32 {
    let x = x.abs();
    if x < 1.0 {
        (1.0 - f64::from(x)) as f32
    } else {
        0.0
    }
}

/// aten's `_compute_indices_min_size_weights_aa` (UpSampleKernel.cpp) for a float tensor,
/// bilinear, align_corners=False, no scale factor: Pillow's `precompute_coeffs` in float32,
/// with C++'s promotions to double where the source has a double literal.
fn aten_aa_taps(in_size: usize, out_size: usize) -> Taps<f32> {
    // `area_pixel_compute_scale<float>`: input_size / output_size in float.
    let scale = in_size as f32 / out_size as f32;
    // `(interp_size * 0.5) * scale` with interp_size = 2.
    let support = if scale >= 1.0 { scale } else { 1.0 };
    let max_len = support.ceil() as i64 * 2 + 1;
    let invscale = if scale >= 1.0 {
        (1.0 / f64::from(scale)) as f32
    } else {
        1.0
    };
    let mut taps = Taps::with_capacity(out_size, max_len as usize);
    for i in 0..out_size {
        let center = (f64::from(scale) * (i as f64 + 0.5)) as f32;
        let start = ((f64::from(center - support) + 0.5) as i64).max(0);
        let end = ((f64::from(center + support) + 0.5) as i64).min(in_size as i64);
        // aten clips the rare window one longer than max_interp_size.
        let len = (end - start).clamp(0, max_len) as usize;
        let at = taps.weights.len();
        let mut total = 0.0f32;
        for j in 0..len {
            let d = (j as i64 + start) as f32 - center;
            let w = aa_bilinear(((f64::from(d) + 0.5) * f64::from(invscale)) as f32);
            taps.weights.push(w);
            total += w;
        }
        if total != 0.0 {
            taps.weights[at..].iter_mut().for_each(|w| *w /= total);
        }
        taps.close(start as usize, at);
    }
    taps
}

/// Transpose of a row-major `rows x cols` matrix into `dst` (`cols x rows`).
fn transpose<T: Copy>(src: &[T], rows: usize, cols: usize, dst: &mut [T]) {
    for (c, out) in dst.chunks_exact_mut(rows).take(cols).enumerate() {
        for (o, row) in out.iter_mut().zip(src.chunks_exact(cols)) {
            *o = row[c];
        }
    }
}

/// The signature of a vertical pass: `(src, stride, cols, row_base, taps, dst)`.
type VerticalPass<T, W> = fn(&[T], usize, Range<usize>, usize, &Taps<W>, &mut [T]);

/// A horizontal pass over rows `rows` of `src` (`src_w` pixels of `P` values) into `dst`, run
/// as the vertical pass `vertical` (which vectorises): `S` rows at a time (the strip and its
/// transposes stay in L1), transposed, passed, and transposed back. Each output is the same
/// sum in the same order as the per-pixel loop of `ImagingResampleHorizontal_*` /
/// `interpolate_aa_single_dim`.
fn horizontal_by_strips<T: Copy + Default, W, const P: usize, const S: usize>(
    src: &[T],
    src_w: usize,
    rows: Range<usize>,
    taps: &Taps<W>,
    vertical: VerticalPass<T, W>,
    dst: &mut [T],
) {
    let out_w = taps.windows.len();
    let mut cols_in = vec![T::default(); src_w * S * P];
    let mut cols_out = vec![T::default(); out_w * S * P];
    let block = &src[rows.start * src_w * P..rows.end * src_w * P];
    for (strip, out) in block
        .chunks(S * src_w * P)
        .zip(dst.chunks_mut(S * out_w * P))
    {
        let n = strip.len() / (src_w * P);
        let (ci, co) = (
            &mut cols_in[..src_w * n * P],
            &mut cols_out[..out_w * n * P],
        );
        transpose(
            strip.as_chunks::<P>().0,
            n,
            src_w,
            ci.as_chunks_mut::<P>().0,
        );
        vertical(ci, n * P, 0..n * P, 0, taps, co);
        transpose(co.as_chunks::<P>().0, out_w, n, out.as_chunks_mut::<P>().0);
    }
}

/// Floats per block of [`vertical_f32`]: its sums stay in registers across the taps.
const F32_LANES: usize = 16;

/// One block of `N` outputs of [`vertical_f32`]: `t0 * w0`, then `+= t * w` tap by tap, in
/// float32, per lane as the unblocked loop forms it.
#[inline(always)]
fn vertical_block_f32<const N: usize>(
    rows: &[f32],
    x: usize,
    stride: usize,
    k: &[f32],
    out: &mut [f32],
) {
    let mut acc = [0.0f32; N];
    let Some((&w0, rest)) = k.split_first() else {
        out.fill(0.0);
        return;
    };
    for (a, &t) in acc.iter_mut().zip(&rows[x..x + N]) {
        *a = t * w0;
    }
    for (j, &w) in rest.iter().enumerate() {
        let at = (j + 1) * stride + x;
        for (a, &t) in acc.iter_mut().zip(&rows[at..at + N]) {
            *a += t * w;
        }
    }
    out.copy_from_slice(&acc);
}

/// The vertical pass row by row, as [`vertical_u8`] lays it out: the same per-pixel sums in
/// the same order, vectorised.
fn vertical_f32(
    src: &[f32],
    stride: usize,
    cols: Range<usize>,
    row_base: usize,
    taps: &Taps<f32>,
    dst: &mut [f32],
) {
    let n = cols.len();
    if n == 0 {
        return;
    }
    for ((start, k), out) in taps.iter().zip(dst.chunks_exact_mut(n)) {
        let rows = &src[(start - row_base) * stride + cols.start..];
        if n < F32_LANES {
            for (x, o) in out.iter_mut().enumerate() {
                let mut taps = k.iter().enumerate().map(|(j, &w)| rows[j * stride + x] * w);
                *o = taps
                    .next()
                    .map_or(0.0, |first| taps.fold(first, |a, t| a + t));
            }
            continue;
        }
        let mut x = 0;
        while x < n {
            let x0 = x.min(n - F32_LANES);
            vertical_block_f32::<F32_LANES>(rows, x0, stride, k, &mut out[x0..x0 + F32_LANES]);
            x = x0 + F32_LANES;
        }
    }
}

/// torchvision `Resize((out_h, out_w), antialias=True)` of a float CHW tensor: aten's
/// `_upsample_bilinear2d_aa` on CPU (`separable_upsample_generic_Nd_kernel_impl`), the
/// horizontal pass first, each skipped when its size is unchanged, weights and sums in float32.
/// The weights are Pillow's bilinear ones but in float32, with the scale and each window's
/// centre rounded to float32 as aten does: on values in [0, 1] this agrees with Pillow's mode
/// "F" resize to ~2e-6 on small images, and by up to ~5e-5 on 640-pixel axes with sharp edges
/// (a float32 centre near 640 is only good to 6e-5 pixels). torch builds whose AVX2 kernels
/// fuse multiply-adds differ from this in the last bits.
pub fn resize_f32_aa(
    chw: &[f32],
    c: usize,
    in_h: usize,
    in_w: usize,
    out_h: usize,
    out_w: usize,
) -> Result<Vec<f32>, ResampleError> {
    check_shape("input tensor", in_w, in_h, c, chw.len())?;
    let out_len = shape_len("output tensor", out_w, out_h, c)?;
    let htaps = (out_w != in_w).then(|| aten_aa_taps(in_w, out_w));
    let vtaps = (out_h != in_h).then(|| aten_aa_taps(in_h, out_h));
    let mut out = vec![0.0f32; out_len];
    let horizontal = |src: &[f32], rows, h: &Taps<f32>, dst: &mut [f32]| {
        horizontal_by_strips::<f32, f32, 1, 16>(src, in_w, rows, h, vertical_f32, dst);
    };
    let mut tmp = match (&htaps, &vtaps) {
        (Some(_), Some(v)) => {
            vec![0.0f32; shape_len("intermediate tensor", out_w, v.span().len(), 1)?]
        }
        _ => Vec::new(),
    };
    let planes = chw
        .chunks_exact(in_w * in_h)
        .zip(out.chunks_exact_mut(out_w * out_h));
    for (src, dst) in planes {
        match (&htaps, &vtaps) {
            (None, None) => dst.copy_from_slice(src),
            (Some(h), None) => horizontal(src, 0..in_h, h, dst),
            (None, Some(v)) => vertical_f32(src, in_w, 0..in_w, 0, v, dst),
            (Some(h), Some(v)) => {
                let rows = v.span();
                horizontal(src, rows.clone(), h, &mut tmp);
                vertical_f32(&tmp, out_w, 0..out_w, rows.start, v, dst);
            }
        }
    }
    Ok(out)
}

/// One output index's two neighbours and weights.
#[derive(Clone, Copy, Debug)]
struct Lerp {
    i0: usize,
    i1: usize,
    w0: f32,
    w1: f32,
}

impl Lerp {
    /// `lambda0 = 1 - lambda1`, in float.
    fn new(i0: usize, i1: usize, w1: f32) -> Self {
        Self {
            i0,
            i1,
            w0: 1.0 - w1,
            w1,
        }
    }
}

/// aten's `compute_source_index_and_lambda` (UpSample.h), align_corners=False, no scale
/// factor, in float: src = scale * (dst + 0.5) - 0.5 clamped at 0, i0 = min(floor(src), in - 1),
/// i1 = i0 + 1 except at the last index, lambda1 = clamp(src - i0, 0, 1). Equal sizes copy.
fn aten_linear_axis(in_size: usize, out_size: usize) -> Vec<Lerp> {
    if in_size == out_size {
        return (0..out_size).map(|i| Lerp::new(i, i, 0.0)).collect();
    }
    let scale = in_size as f32 / out_size as f32;
    let last = in_size - 1;
    (0..out_size)
        .map(|i| {
            let real = (scale * (i as f32 + 0.5) - 0.5).max(0.0);
            let i0 = (real.floor() as usize).min(last);
            let w1 = (real - i0 as f32).clamp(0.0, 1.0);
            Lerp::new(i0, if i0 < last { i0 + 1 } else { i0 }, w1)
        })
        .collect()
}

fn lerp_row(row: &[f32], xs: &[Lerp], out: &mut [f32]) {
    for (o, l) in out.iter_mut().zip(xs) {
        *o = row[l.i0] * l.w0 + row[l.i1] * l.w1;
    }
}

/// torch `F.interpolate(x, (out_h, out_w), mode="bilinear", align_corners=False)` of one
/// channel without antialias (aten `upsample_bilinear2d`, CPU): the value is
/// `(r0[x0] * wx0 + r0[x1] * wx1) * wy0 + (r1[x0] * wx0 + r1[x1] * wx1) * wy1` in float32, as
/// the 2-D `Interpolate` loop and the separable kernel both form it. SAM 2 upsamples its
/// 256x256 mask logits this way. Each input row is interpolated along x once per pair of
/// output rows that share it.
pub fn upsample_bilinear_f32(
    src: &[f32],
    in_h: usize,
    in_w: usize,
    out_h: usize,
    out_w: usize,
) -> Result<Vec<f32>, ResampleError> {
    check_shape("input map", in_w, in_h, 1, src.len())?;
    let mut out = vec![0.0f32; shape_len("output map", out_w, out_h, 1)?];
    let xs = aten_linear_axis(in_w, out_w);
    let ys = aten_linear_axis(in_h, out_h);
    let row = |i: usize| &src[i * in_w..(i + 1) * in_w];
    let (mut t0, mut t1) = (vec![0.0f32; out_w], vec![0.0f32; out_w]);
    let mut have: Option<(usize, usize)> = None;
    for (ly, out_row) in ys.iter().zip(out.chunks_exact_mut(out_w)) {
        if have != Some((ly.i0, ly.i1)) {
            if have.map(|(_, i1)| i1) == Some(ly.i0) {
                std::mem::swap(&mut t0, &mut t1);
            } else {
                lerp_row(row(ly.i0), &xs, &mut t0);
            }
            lerp_row(row(ly.i1), &xs, &mut t1);
            have = Some((ly.i0, ly.i1));
        }
        for ((o, &a), &b) in out_row.iter_mut().zip(&t0).zip(&t1) {
            *o = a * ly.w0 + b * ly.w1;
        }
    }
    Ok(out)
}

/// torchvision `to_tensor` then `normalize(mean, std)`: CHW float32 of `(x / 255 - mean) /
/// std`, each step a float32 division or subtraction as torch does it (true division, no
/// reciprocal), so the values are bit-identical to float32 numpy's. A 256-entry table per
/// channel holds those values. Mean 0 and std 1 give `to_tensor` alone, bit for bit (SAM 2
/// resizes the [0, 1] tensor before it normalises).
pub fn to_chw_normalized(
    img: &RgbImage,
    mean: [f32; 3],
    std: [f32; 3],
) -> Result<Vec<f32>, ResampleError> {
    let (w, h) = (img.width as usize, img.height as usize);
    check_shape("image", w, h, 3, img.data.len())?;
    let n = w * h;
    for (channel, (&m, &s)) in mean.iter().zip(&std).enumerate() {
        if !m.is_finite() {
            return Err(ResampleError::BadMean { channel, value: m });
        }
        if !s.is_finite() || s == 0.0 {
            return Err(ResampleError::BadStd { channel, value: s });
        }
    }
    let lut: [[f32; 256]; 3] =
        std::array::from_fn(|c| std::array::from_fn(|v| (v as f32 / 255.0 - mean[c]) / std[c]));
    // One plane at a time: a sequential write each, and no zeroing beforehand.
    let (px, _) = img.data.as_chunks::<3>();
    let mut out = Vec::with_capacity(3 * n);
    out.extend(px.iter().map(|p| lut[0][usize::from(p[0])]));
    out.extend(px.iter().map(|p| lut[1][usize::from(p[1])]));
    out.extend(px.iter().map(|p| lut[2][usize::from(p[2])]));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    type TestResult = Result<(), Box<dyn std::error::Error>>;

    fn fixture(name: &str) -> Result<Vec<u8>, Box<dyn std::error::Error>> {
        // Relative to the crate, so the tests run from any directory.
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/resample")
            .join(name);
        std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()).into())
    }

    fn f32s(bytes: &[u8]) -> Vec<f32> {
        bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    }

    /// The lines of cases.txt whose first field is `kind`, split into fields.
    fn cases(kind: &str) -> Result<Vec<Vec<String>>, Box<dyn std::error::Error>> {
        let text = String::from_utf8(fixture("cases.txt")?)?;
        let rows: Vec<Vec<String>> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| l.split_whitespace().map(str::to_owned).collect::<Vec<_>>())
            .filter(|f| f.first().map(String::as_str) == Some(kind))
            .collect();
        assert!(!rows.is_empty(), "no `{kind}` cases in cases.txt");
        Ok(rows)
    }

    /// make.py's `pattern`: a chirp with texture, so the big cases need no stored source.
    fn pattern(w: usize, h: usize) -> RgbImage {
        let mut data = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let v =
                        x * x * 3 + y * y * 5 + x * y * 7 + c * 85 + (((x * 13) ^ (y * 29)) & 63);
                    data.push((v & 255) as u8);
                }
            }
        }
        RgbImage {
            width: w as u32,
            height: h as u32,
            data,
        }
    }

    fn source(field: &str, w: usize, h: usize) -> Result<RgbImage, Box<dyn std::error::Error>> {
        if field == "pattern" {
            return Ok(pattern(w, h));
        }
        RgbImage::from_raw(w as u32, h as u32, fixture(field)?)
            .ok_or_else(|| format!("{field} is not {w}x{h} RGB").into())
    }

    fn fnv1a64(data: &[u8]) -> u64 {
        data.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
    }

    /// Fields `from..from + N` of a case as numbers.
    fn nums<const N: usize>(
        f: &[String],
        from: usize,
    ) -> Result<[usize; N], Box<dyn std::error::Error>> {
        let mut out = [0; N];
        for (o, field) in out.iter_mut().zip(f.iter().skip(from)) {
            *o = field.parse()?;
        }
        Ok(out)
    }

    fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    #[test]
    fn u8_resize_matches_pillow_byte_for_byte() -> TestResult {
        assert_eq!(
            fnv1a64(b"a"),
            0xaf63_dc4c_8601_ec8c,
            "FNV-1a 64 reference vector"
        );
        for f in cases("u8")? {
            let [_, src, _, _, _, _, filter, order, expect] = f.as_slice() else {
                return Err(format!("bad u8 case {f:?}").into());
            };
            let [w, h, ow, oh] = nums(&f, 2)?;
            let (ow, oh) = (u32::try_from(ow)?, u32::try_from(oh)?);
            let img = source(src, w, h)?;
            let filter = match filter.as_str() {
                "bilinear" => Filter::Bilinear,
                "bicubic" => Filter::Bicubic,
                other => return Err(format!("unknown filter {other}").into()),
            };
            let orders: &[PassOrder] = match order.as_str() {
                "any" => &[PassOrder::Pillow13, PassOrder::Pillow12],
                "pil13" => &[PassOrder::Pillow13],
                "pil12" => &[PassOrder::Pillow12],
                other => return Err(format!("unknown order {other}").into()),
            };
            for &o in orders {
                let got = resize_u8_pil_ordered(&img, ow, oh, filter, o)?;
                assert_eq!((got.width, got.height), (ow, oh));
                let case = format!("{src} {w}x{h} -> {ow}x{oh} {filter:?} {o:?}");
                if let Some(hex) = expect.strip_prefix("fnv:") {
                    assert_eq!(fnv1a64(&got.data), u64::from_str_radix(hex, 16)?, "{case}");
                } else {
                    let want = fixture(expect)?;
                    assert_eq!(got.data.len(), want.len(), "{case}");
                    let differ = got.data.iter().zip(&want).filter(|(a, b)| a != b).count();
                    assert_eq!(differ, 0, "{case}: {differ} bytes differ");
                }
            }
            if orders.contains(&PassOrder::Pillow13) {
                let a = resize_u8_pil(&img, ow, oh, filter)?;
                let b = resize_u8_pil_ordered(&img, ow, oh, filter, PassOrder::Pillow13)?;
                assert_eq!(a, b);
            }
        }
        Ok(())
    }

    #[test]
    fn f32_antialias_matches_pillow_mode_f() -> TestResult {
        for f in cases("f32aa")? {
            let [_, src, _, _, _, _, chans, expect] = f.as_slice() else {
                return Err(format!("bad f32aa case {f:?}").into());
            };
            let [w, h, ow, oh] = nums(&f, 2)?;
            let img = source(src, w, h)?;
            let keep: &[usize] = if chans == "g" { &[1] } else { &[0, 1, 2] };
            let chw: Vec<f32> = keep
                .iter()
                .flat_map(|&c| {
                    img.data
                        .chunks_exact(3)
                        .map(move |p| f32::from(p[c]) / 255.0)
                })
                .collect();
            let got = resize_f32_aa(&chw, keep.len(), h, w, oh, ow)?;
            let d = max_abs_diff(&got, &f32s(&fixture(expect)?));
            assert!(d <= 1e-5, "{src} {w}x{h} -> {ow}x{oh}: max |diff| {d}");
        }
        Ok(())
    }

    #[test]
    fn bilinear_upsample_matches_numpy_reference() -> TestResult {
        for f in cases("up")? {
            let [_, src, _, _, _, _, expect] = f.as_slice() else {
                return Err(format!("bad up case {f:?}").into());
            };
            let [w, h, ow, oh] = nums(&f, 2)?;
            let got = upsample_bilinear_f32(&f32s(&fixture(src)?), h, w, oh, ow)?;
            let d = max_abs_diff(&got, &f32s(&fixture(expect)?));
            assert!(d <= 1e-5, "{w}x{h} -> {ow}x{oh}: max |diff| {d}");
        }
        Ok(())
    }

    #[test]
    fn normalisation_is_bit_identical_to_numpy() -> TestResult {
        for f in cases("norm")? {
            let [_, src, _, _, expect] = f.as_slice() else {
                return Err(format!("bad norm case {f:?}").into());
            };
            let [w, h] = nums(&f, 2)?;
            let img = source(src, w, h)?;
            let got = to_chw_normalized(&img, [0.485, 0.456, 0.406], [0.229, 0.224, 0.225])?;
            let want = f32s(&fixture(expect)?);
            assert_eq!(got.len(), want.len());
            assert!(
                got.iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
        }
        Ok(())
    }

    #[test]
    fn one_pixel_and_same_size_resizes() -> TestResult {
        let px = RgbImage {
            width: 1,
            height: 1,
            data: vec![200, 17, 99],
        };
        for filter in [Filter::Bilinear, Filter::Bicubic] {
            assert_eq!(resize_u8_pil(&px, 1, 1, filter)?, px);
            let up = resize_u8_pil(&px, 4, 3, filter)?;
            assert!(up.data.chunks_exact(3).all(|p| p == [200, 17, 99]));
            let down = resize_u8_pil(&pattern(37, 23), 1, 1, filter)?;
            assert_eq!(down.data.len(), 3);
            let img = pattern(37, 23);
            assert_eq!(resize_u8_pil(&img, 37, 23, filter)?, img);
        }
        assert_eq!(resize_f32_aa(&[0.25], 1, 1, 1, 3, 4)?, vec![0.25; 12]);
        assert_eq!(upsample_bilinear_f32(&[-3.5], 1, 1, 2, 5)?, vec![-3.5; 10]);
        let plane: Vec<f32> = (0..35).map(|i| i as f32 * 0.1).collect();
        assert_eq!(resize_f32_aa(&plane, 1, 5, 7, 5, 7)?, plane);
        assert_eq!(upsample_bilinear_f32(&plane, 5, 7, 5, 7)?, plane);
        Ok(())
    }

    #[test]
    fn a_window_is_the_crop_of_the_whole_resize() -> TestResult {
        // Upscale (horizontal first), a tall shrink (vertical first) and a skipped pass.
        for (w, h, ow, oh) in [(37, 23, 90, 61), (30, 97, 24, 31), (40, 33, 40, 70)] {
            let img = pattern(w, h);
            for filter in [Filter::Bilinear, Filter::Bicubic] {
                let full = resize_u8_pil(&img, ow, oh, filter)?;
                let (xs, ys) = (3..ow - 5, 7..oh - 2);
                let win = resize_u8_pil_window(&img, (ow, oh), filter, xs.clone(), ys.clone())?;
                assert_eq!((win.width, win.height), (xs.len() as u32, ys.len() as u32));
                let stride = ow as usize * 3;
                let want: Vec<u8> = ys
                    .flat_map(|v| {
                        let at = v as usize * stride;
                        full.data[at + xs.start as usize * 3..at + xs.end as usize * 3].to_vec()
                    })
                    .collect();
                assert_eq!(win.data, want, "{w}x{h} -> {ow}x{oh} {filter:?}");
            }
        }
        Ok(())
    }

    /// The error's message, or "" when the call succeeded.
    fn fails<T>(r: Result<T, ResampleError>) -> String {
        r.err().map(|e| e.to_string()).unwrap_or_default()
    }

    #[test]
    fn zero_sizes_and_wrong_lengths_are_typed_errors() {
        let (img, empty) = (pattern(4, 3), RgbImage::default());
        let short = RgbImage {
            width: 4,
            height: 3,
            data: vec![0; 35],
        };
        #[rustfmt::skip]
        let cases = [
            (fails(resize_u8_pil(&img, 0, 5, Filter::Bilinear)), "output image has a zero size (0x5, 3 channels)"),
            (fails(resize_u8_pil(&empty, 2, 2, Filter::Bicubic)), "input image has a zero size (0x0, 3 channels)"),
            (fails(resize_u8_pil(&short, 2, 2, Filter::Bicubic)), "input image has 35 values, expected 36"),
            (fails(resize_u8_pil_window(&img, (8, 6), Filter::Bilinear, 2..9, 0..6)), "window x 2..9, y 0..6 is empty or leaves the 8x6 output"),
            (fails(resize_u8_pil_window(&img, (8, 6), Filter::Bilinear, 3..3, 0..6)), "window x 3..3, y 0..6 is empty or leaves the 8x6 output"),
            (fails(resize_f32_aa(&[0.0; 12], 0, 3, 4, 2, 2)), "input tensor has a zero size (4x3, 0 channels)"),
            (fails(resize_f32_aa(&[0.0; 11], 1, 3, 4, 2, 2)), "input tensor has 11 values, expected 12"),
            (fails(upsample_bilinear_f32(&[0.0; 12], 3, 4, 2, 0)), "output map has a zero size (0x2, 1 channels)"),
            (fails(to_chw_normalized(&img, [0.5; 3], [0.2, 0.0, 0.2])), "std of channel 1 is 0; it must be finite and non-zero"),
            (fails(to_chw_normalized(&img, [0.5, 0.5, f32::NAN], [0.2; 3])), "mean of channel 2 is NaN; it must be finite"),
            (fails(to_chw_normalized(&empty, [0.5; 3], [0.2; 3])), "image has a zero size (0x0, 3 channels)"),
        ];
        for (got, want) in cases {
            assert_eq!(got, want);
        }
        let huge = resize_f32_aa(&[0.0; 4], 1, 2, 2, usize::MAX / 2, 3);
        assert!(matches!(huge, Err(ResampleError::TooLarge { .. })));
    }
}
