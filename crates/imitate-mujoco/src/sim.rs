//! One MuJoCo simulation: a shared compiled model and this instance's data.
//!
//! Models are compiled once per process from the XML files embedded in the
//! crate and shared (`Arc`) by every env and thread; each env owns its
//! `MjData`. Stepping follows gymnasium's `MujocoEnv`: the raw action goes to
//! `ctrl` (MuJoCo clamps it to `ctrlrange` internally), `frame_skip` physics
//! steps, then `mj_rnePostConstraint` so that `cfrc_ext` is current.

use std::sync::{Arc, OnceLock};

use mujoco_rs::prelude::*;

use crate::{Error, Result};

/// A compiled model, shared by every [`Sim`] of that model.
pub type SharedModel = Arc<MjModel>;

/// Compiles `xml` once per process and hands out the shared model.
pub(crate) fn shared(
    cell: &'static OnceLock<std::result::Result<SharedModel, String>>,
    name: &'static str,
    xml: &'static str,
) -> Result<SharedModel> {
    cell.get_or_init(|| {
        MjModel::from_xml_string(xml)
            .map(Arc::new)
            .map_err(|e| e.to_string())
    })
    .clone()
    .map_err(|why| Error::Model {
        model: name.to_string(),
        why,
    })
}

/// A MuJoCo data instance on a shared model.
pub struct Sim {
    /// This instance's state (it holds the model).
    pub data: MjData<SharedModel>,
    /// Physics steps per env step.
    pub frame_skip: usize,
}

impl Sim {
    /// A fresh data (the `mj_resetData` state) on `model`.
    pub fn new(model: SharedModel, frame_skip: usize) -> Sim {
        Sim {
            data: MjData::new(model),
            frame_skip,
        }
    }

    /// The model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// Index of body `name` (errors name the model's bodies' owner).
    pub fn body(&self, name: &str) -> Result<usize> {
        self.model()
            .name_to_id(MjtObjBase::mjOBJ_BODY, name)
            .ok_or_else(|| Error::Model {
                model: "mujoco".into(),
                why: format!("the model has no body named `{name}`"),
            })
    }

    /// Env time step: physics step times `frame_skip`.
    pub fn dt(&self) -> f64 {
        self.model().ffi().opt.timestep * self.frame_skip as f64
    }

    /// Sets positions and velocities and recomputes derived quantities
    /// (gymnasium's `set_state`: copy, then `mj_forward`).
    pub fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) {
        self.data.qpos_mut().copy_from_slice(qpos);
        self.data.qvel_mut().copy_from_slice(qvel);
        self.data.forward();
    }

    /// Applies `ctrl` unclipped and advances `frame_skip` physics steps.
    pub fn step(&mut self, ctrl: &[f64]) {
        self.data.ctrl_mut().copy_from_slice(ctrl);
        for _ in 0..self.frame_skip {
            self.data.step();
        }
        self.data.rne_post_constraint();
    }

    /// Position of body `b`'s frame (gymnasium's `get_body_com`).
    pub fn xpos(&self, b: usize) -> [f64; 3] {
        self.data.xpos()[b]
    }
}
