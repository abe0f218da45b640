//! System 1, learned variant (LTM-S): â(i+j) = F(ŷ(i, i+k), x_i, x_{i+j}) (paper eq. 3),
//! evaluated by an [`ActionHead`] on the channel-concatenated `[flow, x_i, x_{i+j}]`.

use half::f16;

use crate::config::{self, ACTION_DIM, ImageShape, VIT_CURRENT_RGB_AT, VIT_START_RGB_AT};
use crate::error::{Error, Slot, Stage, check_len};
use crate::model::ActionHead;
use crate::motion;
use crate::scalar::all_finite;
use crate::storage::Storage;

/// The learned action mapping, bound to one head and its input arena.
#[derive(Debug)]
pub struct LearnedSystem1<'a, A: ActionHead> {
    shape: ImageShape,
    head: A,
    input: Storage<'a, f16>,
}

impl<'a, A: ActionHead> LearnedSystem1<'a, A> {
    /// `input` (a slice or a `Vec`) must hold [`config::vit_input_len`] elements for the
    /// head's shape.
    pub fn new(head: A, input: impl Into<Storage<'a, f16>>) -> Result<Self, Error> {
        let input = input.into();
        let shape = head.shape();
        config::validate_shape(shape)?;
        check_len(Slot::VitInput, config::vit_input_len(shape), input.len())?;
        Ok(LearnedSystem1 { shape, head, input })
    }

    /// The image shape this mapping takes.
    pub fn shape(&self) -> ImageShape {
        self.shape
    }

    /// Maps the encoded forecast `flow` made at `start` (x_i) to an action at `current`
    /// (x_{i+j}). The action is clamped to [-1, 1].
    pub fn act(&mut self, flow: &[f16], start: &[u8], current: &[u8]) -> Result<[f32; ACTION_DIM], Error> {
        let n = self.shape.pixels();
        check_len(Slot::Flow, config::flow_len(self.shape), flow.len())?;
        check_len(Slot::StartFrame, config::frame_len(self.shape), start.len())?;
        check_len(Slot::CurrentFrame, config::frame_len(self.shape), current.len())?;
        if !all_finite(flow) {
            return Err(Error::NonFinite(Stage::Input));
        }
        let (f, rest) = self.input.split_at_mut(VIT_START_RGB_AT * n);
        let (s, c) = rest.split_at_mut((VIT_CURRENT_RGB_AT - VIT_START_RGB_AT) * n);
        motion::flow_enc_to_model(flow, f)?;
        motion::frame_to_planes(self.shape, start, s)?;
        motion::frame_to_planes(self.shape, current, c)?;
        let mut a = [0.0f32; ACTION_DIM];
        self.head.act(&self.input, &mut a)?;
        if !a.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite(Stage::ActionHead));
        }
        Ok(a.map(|v| v.clamp(-1.0, 1.0)))
    }
}
