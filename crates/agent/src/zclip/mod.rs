//! zclip: a CLIP learned from pixels in zson's houses (#28). CLIP's recipe, run here: RGB renders
//! of the train houses against captions of what each view shows, a symmetric InfoNCE loss with a
//! learned temperature, image and text in one 1024-d space (CLIP RN50's). Its inputs are RGB
//! pixels and text only: the semantic pixels that write the captions are the training labels,
//! never the model's input, so an agent using zclip has no privileged perception.
//!
//! This module holds the training data, the model and its goal encoder so far: [`captions`]
//! (what a view is called), [`views`] (which views of a house are drawn, and how), [`model`] (the
//! towers and the loss) and [`encoder`] (a checkpoint's file and its [`GoalEncoder`]).
//!
//! [`GoalEncoder`]: crate::encoder::GoalEncoder

pub mod captions;
pub mod encoder;
pub mod model;
pub mod views;
