//! Vehicle colours: a palette of real car paints and the paper's naming rule (luminance picks
//! black / white / gray first, otherwise the nearest of 18 named colours in RGB).

/// The 18 named colours a chromatic paint can be called by.
pub const NAMED_COLORS: [(&str, [u8; 3]); 18] = [
    ("red", [200, 30, 30]),
    ("dark red", [120, 15, 20]),
    ("orange", [240, 120, 20]),
    ("yellow", [235, 210, 40]),
    ("gold", [190, 160, 70]),
    ("green", [40, 160, 60]),
    ("dark green", [20, 80, 40]),
    ("olive", [110, 115, 50]),
    ("blue", [40, 90, 200]),
    ("dark blue", [20, 35, 100]),
    ("light blue", [120, 170, 225]),
    ("purple", [110, 50, 140]),
    ("pink", [230, 130, 170]),
    ("brown", [110, 70, 40]),
    ("beige", [210, 190, 150]),
    ("silver", [185, 188, 192]),
    ("light gray", [160, 162, 165]),
    ("dark gray", [70, 72, 76]),
];

/// Car paints with a weight each (roughly the global popularity of car colours).
pub const CAR_PAINTS: [([u8; 3], f32); 20] = [
    ([245, 245, 242], 18.0), // white
    ([12, 12, 14], 15.0),    // black
    ([128, 128, 130], 9.0),  // gray
    ([188, 190, 194], 8.0),  // silver
    ([162, 163, 166], 5.0),  // light gray
    ([68, 70, 74], 5.0),     // dark gray
    ([190, 25, 30], 6.0),    // red
    ([115, 18, 24], 4.0),    // dark red
    ([35, 85, 190], 5.0),    // blue
    ([22, 36, 95], 4.0),     // dark blue
    ([125, 172, 222], 2.0),  // light blue
    ([35, 150, 60], 2.0),    // green
    ([25, 78, 42], 2.0),     // dark green
    ([232, 205, 45], 2.0),   // yellow
    ([236, 118, 25], 3.0),   // orange
    ([108, 68, 40], 2.0),    // brown
    ([208, 188, 148], 2.0),  // beige
    ([186, 158, 72], 1.5),   // gold
    ([108, 48, 138], 1.5),   // purple
    ([228, 128, 168], 1.0),  // pink
];

/// Bicycle frames: fewer paints than cars (the seen vocabulary names nine bicycle colours).
pub const BICYCLE_PAINTS: [([u8; 3], f32); 9] = [
    ([14, 14, 16], 5.0),    // black
    ([240, 240, 236], 3.0), // white
    ([128, 128, 130], 2.0), // gray
    ([195, 30, 32], 4.0),   // red
    ([38, 88, 195], 4.0),   // blue
    ([38, 155, 62], 2.0),   // green
    ([232, 206, 45], 1.5),  // yellow
    ([238, 120, 24], 1.5),  // orange
    ([122, 170, 224], 1.5), // light blue
];

/// Motorcycle tanks and fairings (nine colours in the seen vocabulary).
pub const MOTORCYCLE_PAINTS: [([u8; 3], f32); 9] = [
    ([12, 12, 14], 6.0),    // black
    ([244, 244, 240], 2.0), // white
    ([186, 189, 193], 2.0), // silver
    ([192, 26, 30], 3.0),   // red
    ([116, 18, 24], 1.5),   // dark red
    ([236, 118, 25], 2.5),  // orange
    ([36, 152, 60], 2.0),   // green
    ([36, 86, 192], 2.0),   // blue
    ([69, 71, 75], 3.0),    // dark gray
];

/// The colour names a palette's paints are called by, in palette order without repeats.
pub fn palette_names(palette: &[([u8; 3], f32)]) -> Vec<&'static str> {
    let mut names: Vec<&'static str> = Vec::with_capacity(palette.len());
    for (rgb, _) in palette {
        let name = color_name(*rgb);
        if !names.contains(&name) {
            names.push(name);
        }
    }
    names
}

/// Relative luminance in [0, 1] (Rec. 709 weights on the gamma-encoded values).
pub fn luminance(rgb: [u8; 3]) -> f32 {
    (0.2126 * rgb[0] as f32 + 0.7152 * rgb[1] as f32 + 0.0722 * rgb[2] as f32) / 255.0
}

fn saturation(rgb: [u8; 3]) -> f32 {
    let mx = *rgb.iter().max().unwrap() as f32;
    let mn = *rgb.iter().min().unwrap() as f32;
    if mx <= 0.0 {
        0.0
    } else {
        (mx - mn) / mx
    }
}

/// The colour name the instructions use for a vehicle painted `rgb`.
pub fn color_name(rgb: [u8; 3]) -> &'static str {
    let l = luminance(rgb);
    let s = saturation(rgb);
    if l < 0.09 {
        return "black";
    }
    if l > 0.88 && s < 0.12 {
        return "white";
    }
    if s < 0.06 && (0.42..=0.58).contains(&l) {
        return "gray";
    }
    let dist = |c: [u8; 3]| {
        (0..3)
            .map(|k| (rgb[k] as f32 - c[k] as f32).powi(2))
            .sum::<f32>()
    };
    NAMED_COLORS
        .iter()
        .min_by(|a, b| dist(a.1).total_cmp(&dist(b.1)))
        .map(|c| c.0)
        .unwrap_or("gray")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn luminance_first() {
        assert_eq!(color_name([5, 5, 5]), "black");
        assert_eq!(color_name([250, 250, 250]), "white");
        assert_eq!(color_name([128, 128, 128]), "gray");
    }

    #[test]
    fn nearest_named_colour() {
        assert_eq!(color_name([200, 40, 35]), "red");
        assert_eq!(color_name([20, 40, 110]), "dark blue");
        assert_eq!(color_name([160, 160, 166]), "light gray");
        assert_eq!(color_name([70, 70, 75]), "dark gray");
        for (name, rgb) in NAMED_COLORS {
            if !["silver", "light gray", "dark gray"].contains(&name) {
                assert_eq!(color_name(rgb), name);
            }
        }
    }

    #[test]
    fn every_paint_has_its_own_name() {
        // Each palette entry is one distinct name: the vocabulary counts depend on it.
        assert_eq!(palette_names(&CAR_PAINTS).len(), CAR_PAINTS.len());
        assert_eq!(palette_names(&BICYCLE_PAINTS).len(), BICYCLE_PAINTS.len());
        assert_eq!(
            palette_names(&MOTORCYCLE_PAINTS).len(),
            MOTORCYCLE_PAINTS.len()
        );
        let bikes = palette_names(&BICYCLE_PAINTS);
        assert!(
            ["red", "blue"].iter().all(|c| bikes.contains(c)),
            "{bikes:?}"
        );
        let motos = palette_names(&MOTORCYCLE_PAINTS);
        for c in ["black", "orange", "green", "dark gray"] {
            assert!(motos.contains(&c), "{c} not in {motos:?}");
        }
    }
}
