//! The BVH reader: a line-aware tokeniser and an iterative parser of the
//! hierarchy (so a deeply nested file cannot overflow the stack) and the
//! motion, with the format's loose points read as [`super`] describes.

use nalgebra::{UnitQuaternion, Vector3};

use super::{
    check_channels, Bvh, BvhError, Channel, ChannelProblem, EndSite, Joint, Skeleton,
    MAX_FRAME_TIME_S,
};

impl Bvh {
    /// Parses BVH text.
    pub fn parse(text: &str) -> Result<Self, BvhError> {
        parse(text)
    }
}

#[derive(Clone, Copy)]
struct Tok<'a> {
    text: &'a str,
    line: usize,
}

/// Whitespace-separated tokens with their 1-based line numbers.
struct Cursor<'a> {
    lines: &'a [&'a str],
    /// Index of the line `words` iterates.
    line_idx: usize,
    words: std::str::SplitWhitespace<'a>,
    peeked: Option<Option<Tok<'a>>>,
}

impl<'a> Cursor<'a> {
    fn new(lines: &'a [&'a str]) -> Self {
        Cursor {
            lines,
            line_idx: 0,
            words: lines.first().copied().unwrap_or("").split_whitespace(),
            peeked: None,
        }
    }

    fn eof_line(&self) -> usize {
        self.lines.len().max(1)
    }

    fn next(&mut self) -> Option<Tok<'a>> {
        if let Some(p) = self.peeked.take() {
            return p;
        }
        loop {
            if let Some(w) = self.words.next() {
                return Some(Tok {
                    text: w,
                    line: self.line_idx + 1,
                });
            }
            self.line_idx += 1;
            let line = self.lines.get(self.line_idx)?;
            self.words = line.split_whitespace();
        }
    }

    fn peek(&mut self) -> Option<Tok<'a>> {
        if self.peeked.is_none() {
            let t = self.next();
            self.peeked = Some(t);
        }
        self.peeked.flatten()
    }

    fn expect_any(&mut self, expected: &'static str) -> Result<Tok<'a>, BvhError> {
        self.next().ok_or(BvhError::UnexpectedEof {
            line: self.eof_line(),
            expected,
        })
    }

    fn expect(&mut self, word: &'static str) -> Result<Tok<'a>, BvhError> {
        let t = self.expect_any(word)?;
        if t.text.eq_ignore_ascii_case(word) {
            Ok(t)
        } else {
            Err(unexpected(t, word))
        }
    }

    fn number(&mut self, expected: &'static str) -> Result<f64, BvhError> {
        let t = self.expect_any(expected)?;
        parse_number(t.text, t.line)
    }

    /// The rest of line `line` up to a `{`, joined by single spaces.
    fn rest_of_line(&mut self, line: usize) -> String {
        let mut parts = Vec::new();
        while let Some(t) = self.peek() {
            if t.line != line || t.text == "{" {
                break;
            }
            parts.push(t.text);
            self.next();
        }
        parts.join(" ")
    }
}

fn unexpected(t: Tok<'_>, expected: &'static str) -> BvhError {
    BvhError::Unexpected {
        line: t.line,
        expected,
        found: t.text.chars().take(40).collect(),
    }
}

fn parse_number(token: &str, line: usize) -> Result<f64, BvhError> {
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(BvhError::NotANumber {
            line,
            token: token.chars().take(40).collect(),
        }),
    }
}

/// Splits into lines on LF, CRLF or a lone CR.
fn split_lines(text: &str) -> Vec<&str> {
    let mut lines = Vec::new();
    let bytes = text.as_bytes();
    let mut start = 0;
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'\n' => {
                lines.push(&text[start..i]);
                start = i + 1;
            }
            b'\r' => {
                lines.push(&text[start..i]);
                if bytes.get(i + 1) == Some(&b'\n') {
                    i += 1;
                }
                start = i + 1;
            }
            _ => {}
        }
        i += 1;
    }
    if start < text.len() {
        lines.push(&text[start..]);
    }
    lines
}

fn parse(text: &str) -> Result<Bvh, BvhError> {
    let lines = split_lines(text.strip_prefix('\u{feff}').unwrap_or(text));
    let mut cur = Cursor::new(&lines);
    cur.expect("HIERARCHY")?;
    let (joints, end_sites) = parse_hierarchy(&mut cur)?;
    let skeleton = Skeleton::from_checked(joints, end_sites);

    let frames_tok = cur.expect_any("Frames:")?;
    let declared_tok = match frames_tok.text.get(..7) {
        Some(p) if p.eq_ignore_ascii_case("Frames:") && frames_tok.text.len() > 7 => Tok {
            text: &frames_tok.text[7..],
            line: frames_tok.line,
        },
        _ if frames_tok.text.eq_ignore_ascii_case("Frames:") => cur.expect_any("a frame count")?,
        _ => return Err(unexpected(frames_tok, "Frames:")),
    };
    let declared: usize = declared_tok
        .text
        .parse()
        .map_err(|_| unexpected(declared_tok, "a frame count"))?;
    cur.expect("Frame")?;
    let time_tok = cur.expect_any("Time:")?;
    let value_tok = match time_tok.text.get(..5) {
        Some(p) if p.eq_ignore_ascii_case("Time:") && time_tok.text.len() > 5 => Tok {
            text: &time_tok.text[5..],
            line: time_tok.line,
        },
        _ if time_tok.text.eq_ignore_ascii_case("Time:") => cur.expect_any("a frame time")?,
        _ => return Err(unexpected(time_tok, "Time:")),
    };
    let frame_time_s = parse_number(value_tok.text, value_tok.line)?;
    if !(frame_time_s > 0.0 && frame_time_s <= MAX_FRAME_TIME_S) {
        return Err(BvhError::BadFrameTime {
            line: value_tok.line,
            token: value_tok.text.chars().take(40).collect(),
        });
    }
    if let Some(t) = cur.peek().filter(|t| t.line == value_tok.line) {
        return Err(unexpected(t, "end of line after Frame Time"));
    }

    let n_ch = skeleton.channel_count();
    let n_j = skeleton.len();
    let n_t = skeleton.translated.len();
    let data = lines.get(value_tok.line..).unwrap_or(&[]);
    let mut rotations = Vec::with_capacity(n_j * declared.min(data.len()));
    let mut translations = Vec::with_capacity(n_t * declared.min(data.len()));
    let mut values = vec![0.0f64; n_ch];
    let mut frames = 0usize;
    for (k, line) in data.iter().enumerate() {
        let line_no = value_tok.line + k + 1;
        let found = line.split_whitespace().count();
        if found == 0 {
            continue;
        }
        if frames == declared {
            let total = frames + data[k..].iter().filter(|l| !l.trim().is_empty()).count();
            return Err(BvhError::FrameCount {
                line: line_no,
                declared,
                found: total,
            });
        }
        if found != n_ch {
            return Err(BvhError::WrongValueCount {
                line: line_no,
                expected: n_ch,
                found,
            });
        }
        for (v, tok) in values.iter_mut().zip(line.split_whitespace()) {
            *v = parse_number(tok, line_no)?;
        }
        for (j, lay) in skeleton.layout.iter().enumerate() {
            let q = match lay.rotation {
                Some((order, idx)) => order.to_quaternion(idx.map(|i| values[i].to_radians())),
                None => UnitQuaternion::identity(),
            };
            rotations.push(q);
            if lay.translation_slot.is_some() {
                let mut t = skeleton.joints[j].offset;
                for (axis, slot) in lay.position.iter().enumerate() {
                    if let Some(i) = slot {
                        t[axis] = values[*i];
                    }
                }
                translations.push(t);
            }
        }
        frames += 1;
    }
    if frames != declared {
        return Err(BvhError::FrameCount {
            line: declared_tok.line,
            declared,
            found: frames,
        });
    }
    Ok(Bvh {
        skeleton,
        frame_time_s,
        frames,
        rotations,
        translations,
    })
}

/// Parses from after `HIERARCHY` up to and including `MOTION`. Iterative, so a
/// deeply nested file cannot overflow the stack.
fn parse_hierarchy(cur: &mut Cursor<'_>) -> Result<(Vec<Joint>, Vec<EndSite>), BvhError> {
    let mut joints: Vec<Joint> = Vec::new();
    let mut end_sites = Vec::new();
    let mut names = std::collections::HashSet::new();
    // Joints whose `}` has not been read yet.
    let mut open: Vec<usize> = Vec::new();
    loop {
        let expected = if open.is_empty() {
            if joints.is_empty() {
                "ROOT"
            } else {
                "ROOT or MOTION"
            }
        } else {
            "JOINT, End Site or }"
        };
        let Some(t) = cur.next() else {
            return Err(if open.is_empty() && !joints.is_empty() {
                BvhError::MissingMotion {
                    line: cur.eof_line(),
                }
            } else {
                BvhError::UnexpectedEof {
                    line: cur.eof_line(),
                    expected,
                }
            });
        };
        let word = t.text;
        let is = |w: &str| word.eq_ignore_ascii_case(w);
        if open.is_empty() && is("MOTION") && !joints.is_empty() {
            return Ok((joints, end_sites));
        } else if (open.is_empty() && is("ROOT")) || (!open.is_empty() && is("JOINT")) {
            let name = cur.rest_of_line(t.line);
            if name.is_empty() {
                let found = cur.expect_any("a joint name")?;
                return Err(unexpected(found, "a joint name"));
            }
            if !names.insert(name.clone()) {
                return Err(BvhError::DuplicateJoint { line: t.line, name });
            }
            cur.expect("{")?;
            let offset = parse_offset(cur)?;
            let channels_tok = cur.expect("CHANNELS")?;
            let count_tok = cur.expect_any("a channel count")?;
            let count: usize = match count_tok.text.parse() {
                Ok(n) if n <= 6 => n,
                _ => {
                    return Err(BvhError::BadChannelCount {
                        line: count_tok.line,
                        token: count_tok.text.chars().take(40).collect(),
                    })
                }
            };
            let mut channels = Vec::with_capacity(count);
            for _ in 0..count {
                let c = cur.expect_any("a channel name")?;
                channels.push(
                    Channel::parse(c.text).ok_or_else(|| BvhError::UnknownChannel {
                        line: c.line,
                        token: c.text.chars().take(40).collect(),
                    })?,
                );
            }
            let joint = Joint {
                name,
                parent: open.last().copied(),
                offset,
                channels,
            };
            if let Err(p) = check_channels(&joint) {
                return Err(match p {
                    ChannelProblem::Duplicate(c) => BvhError::DuplicateChannel {
                        line: channels_tok.line,
                        joint: joint.name,
                        channel: c.name(),
                    },
                    ChannelProblem::Rotations(count) => BvhError::RotationChannels {
                        line: channels_tok.line,
                        joint: joint.name,
                        count,
                    },
                });
            }
            open.push(joints.len());
            joints.push(joint);
        } else if !open.is_empty() && is("End") {
            cur.expect("Site")?;
            cur.expect("{")?;
            let offset = parse_offset(cur)?;
            cur.expect("}")?;
            if let Some(&parent) = open.last() {
                end_sites.push(EndSite { parent, offset });
            }
        } else if !open.is_empty() && word == "}" {
            open.pop();
        } else {
            return Err(unexpected(t, expected));
        }
    }
}

fn parse_offset(cur: &mut Cursor<'_>) -> Result<Vector3<f64>, BvhError> {
    cur.expect("OFFSET")?;
    let x = cur.number("an OFFSET value")?;
    let y = cur.number("an OFFSET value")?;
    let z = cur.number("an OFFSET value")?;
    Ok(Vector3::new(x, y, z))
}
