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

/// What [`Sim::save_state`] keeps.
#[derive(Clone, Debug, PartialEq)]
pub struct SimState {
    /// Simulation time.
    pub time: f64,
    /// Positions.
    pub qpos: Vec<f64>,
    /// Velocities.
    pub qvel: Vec<f64>,
    /// Actuator activations.
    pub act: Vec<f64>,
    /// The constraint solver's warm start.
    pub qacc_warmstart: Vec<f64>,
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

    /// Everything `mj_step` continues from (time, positions, velocities,
    /// actuator activations and the constraint solver's warm start), so that
    /// a restored simulation steps bit for bit like the original.
    pub fn save_state(&self) -> SimState {
        let d = &self.data;
        SimState {
            time: d.ffi().time,
            qpos: d.qpos().to_vec(),
            qvel: d.qvel().to_vec(),
            act: d.act().to_vec(),
            qacc_warmstart: d.qacc_warmstart().to_vec(),
        }
    }

    /// Restores a [`Sim::save_state`] (lengths checked), recomputing the
    /// derived quantities with `mj_forward`.
    pub fn load_state(&mut self, s: &SimState) -> Result<()> {
        let d = &self.data;
        let want = (d.qpos().len(), d.qvel().len(), d.act().len());
        let got = (s.qpos.len(), s.qvel.len(), s.act.len());
        if want != got || s.qacc_warmstart.len() != want.1 {
            return Err(Error::Shape {
                what: "saved simulation state (qpos, qvel, act)".into(),
                expected: format!("{want:?}"),
                got: format!("{got:?}"),
            });
        }
        self.data.qpos_mut().copy_from_slice(&s.qpos);
        self.data.qvel_mut().copy_from_slice(&s.qvel);
        self.data.act_mut().copy_from_slice(&s.act);
        // SAFETY: a plain field write on the data this Sim owns.
        unsafe { self.data.ffi_mut().time = s.time };
        self.data.forward();
        self.data
            .qacc_warmstart_mut()
            .copy_from_slice(&s.qacc_warmstart);
        Ok(())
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
