//! SVG to pixels with the embedded font, and pixels to PNG. resvg never looks for system
//! fonts here: the only face it knows is the DejaVu Sans compiled into the binary, so a
//! picture is the same on every machine.

use super::ReportError;
use resvg::tiny_skia::{Color, Pixmap, Transform};
use resvg::usvg;
use std::sync::Arc;

/// DejaVu Sans (Bitstream Vera licence, `fonts/LICENSE-DejaVu.txt`), from Debian's
/// fonts-dejavu-core.
pub const FONT_TTF: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

/// The family name SVG text asks for.
pub const FONT_FAMILY: &str = "DejaVu Sans";

fn font_database() -> usvg::fontdb::Database {
    let mut db = usvg::fontdb::Database::new();
    db.load_font_data(FONT_TTF.to_vec());
    // Whatever family an SVG names (layout-rs asks for Times), it gets the one face there is.
    db.set_serif_family(FONT_FAMILY);
    db.set_sans_serif_family(FONT_FAMILY);
    db.set_monospace_family(FONT_FAMILY);
    db
}

fn parse(svg: &str, what: &'static str) -> Result<usvg::Tree, ReportError> {
    let resolver = usvg::FontdbResolver::new(|| Arc::new(font_database()));
    let resolvers = usvg::Resolvers {
        font: &resolver,
        ..usvg::Resolvers::default()
    };
    let opt = usvg::Options {
        font_family: FONT_FAMILY.to_string(),
        ..usvg::Options::default()
    };
    usvg::Tree::from_str(svg, &opt, &resolvers).map_err(|source| ReportError::Svg { what, source })
}

/// A white canvas of the given size.
pub fn white_canvas(width: u32, height: u32) -> Result<Pixmap, ReportError> {
    let mut p = Pixmap::new(width, height).ok_or(ReportError::Canvas { width, height })?;
    p.fill(Color::WHITE);
    Ok(p)
}

/// Renders `svg` at its own size (scaled by `scale`) onto white.
pub fn svg_to_pixmap(svg: &str, scale: f32, what: &'static str) -> Result<Pixmap, ReportError> {
    let tree = parse(svg, what)?;
    let size = tree.size();
    let (w, h) = (
        (size.width() * scale).ceil() as u32,
        (size.height() * scale).ceil() as u32,
    );
    let mut pixmap = white_canvas(w.max(1), h.max(1))?;
    resvg::render(
        &tree,
        Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    Ok(pixmap)
}

/// Renders `svg` over what `pixmap` already holds, one SVG unit per pixel.
pub fn render_over(pixmap: &mut Pixmap, svg: &str, what: &'static str) -> Result<(), ReportError> {
    let tree = parse(svg, what)?;
    resvg::render(&tree, Transform::identity(), &mut pixmap.as_mut());
    Ok(())
}

/// PNG bytes of an opaque pixmap (RGB: the canvases here start white, so premultiplied
/// RGBA and straight RGB are the same colours).
pub fn encode_png(pixmap: &Pixmap, what: &'static str) -> Result<Vec<u8>, ReportError> {
    let rgb: Vec<u8> = pixmap
        .data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, pixmap.width(), pixmap.height());
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let png_err = |source| ReportError::Png { what, source };
        let mut writer = enc.write_header().map_err(png_err)?;
        writer.write_image_data(&rgb).map_err(png_err)?;
        writer.finish().map_err(png_err)?;
    }
    Ok(out)
}

/// The RGB colour of one pixel (tests and checks).
pub fn pixel(pixmap: &Pixmap, x: u32, y: u32) -> Option<[u8; 3]> {
    let p = pixmap.pixel(x, y)?.demultiply();
    Some([p.red(), p.green(), p.blue()])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_drawn_with_the_embedded_font() -> Result<(), ReportError> {
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="120" height="40">
            <text x="4" y="28" font-size="24" font-family="Times" fill="black">table</text></svg>"#;
        let p = svg_to_pixmap(svg, 1.0, "test")?;
        let dark = (0..p.height())
            .flat_map(|y| (0..p.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| pixel(&p, x, y).is_some_and(|c| c[0] < 100))
            .count();
        // Five letters at 24 px ink some hundreds of pixels; no font would ink none.
        assert!(dark > 100, "{dark} dark pixels");
        Ok(())
    }

    #[test]
    fn png_round_trips_size_and_colour() -> Result<(), Box<dyn std::error::Error>> {
        let mut p = white_canvas(3, 2)?;
        p.fill(Color::from_rgba8(10, 20, 30, 255));
        let bytes = encode_png(&p, "test")?;
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info()?;
        let mut buf = vec![0; reader.output_buffer_size().ok_or("size")?];
        let info = reader.next_frame(&mut buf)?;
        assert_eq!((info.width, info.height), (3, 2));
        assert_eq!(&buf[..3], &[10, 20, 30]);
        Ok(())
    }
}
