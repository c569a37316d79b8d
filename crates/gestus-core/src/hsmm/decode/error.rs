//! What the decoders refuse.

/// Why a sequence of log emission scores cannot be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    #[error("decoder: frame {frame} has {got} log emission scores, the HSMM has {want} states")]
    WrongLength {
        frame: usize,
        got: usize,
        want: usize,
    },
    #[error(
        "decoder: frame {frame}, state {state}: log emission {value} (want a finite number or −∞)"
    )]
    BadEmission {
        frame: usize,
        state: usize,
        value: f64,
    },
    #[error("decoder: no segmentation of the sequence has a finite score (emissions of −∞, or a single state whose longest duration is shorter than the sequence)")]
    NoPath,
    #[error("decoder: frame {frame} ends every path (its emissions rule out every class the model allows there); the frame was not taken")]
    ImpossibleFrame { frame: usize },
}
