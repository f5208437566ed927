//! The KMPCs' models of the roll plant (issue #21, docs/rollover.md): each standard model's
//! shipped roll versions ([`ROLL_MODELS`]) and the LHS family's for the scheduled KMPC, loaded
//! per roll set when a controller for that set's plant is first built, so that a planar study
//! needs none of them (nor a `KMPC_MODELS` directory that holds them).
//! A file is refused when it was trained on another plant than its name says.

use super::{check_one_basis, KoopmanVersion};
use kmpc_koopman::{
    lhs_name, roll_model_name, standard_model, KoopmanModel, RollModel, LHS_CRS, ROLL_MODELS,
};
use kmpc_vehicle::plant::PlantModel;
use kmpc_vehicle::roll::params::RollParams;
use std::sync::OnceLock;

/// Shipped roll model `m`, checked to be trained on the roll plant of its transfer kind.
fn load_roll_model(m: &RollModel) -> Result<KoopmanModel, String> {
    let model = standard_model(m.name).map_err(|e| e.to_string())?;
    match model.meta.roll_plant.as_deref() {
        Some(plant) if plant == m.transfer => Ok(model),
        plant => Err(format!(
            "model {} was trained on the {} plant, not the {} roll plant",
            m.name,
            plant.map_or("planar".to_string(), |p| format!("{p} roll")),
            m.transfer
        )),
    }
}

/// The transfer kinds of the shipped roll sets ([`RollParams::transfer_name`]).
const TRANSFERS: [&str; 2] = ["dynamic", "quasi-static"];

/// One value per roll set, each loaded when a controller for that set's plant is first built
/// (a sweep on one set loads nothing of the other's).
struct PerTransfer<T>([OnceLock<Result<T, String>>; 2]);

impl<T> Default for PerTransfer<T> {
    fn default() -> Self {
        Self([OnceLock::new(), OnceLock::new()])
    }
}

impl<T> PerTransfer<T> {
    /// The value of transfer kind `transfer`, loaded by `load` the first time.
    fn get(&self, transfer: &str, load: impl FnOnce() -> Result<T, String>) -> Result<&T, String> {
        let i = TRANSFERS
            .iter()
            .position(|t| *t == transfer)
            .expect("a shipped roll set's transfer kind");
        self.0[i].get_or_init(load).as_ref().map_err(Clone::clone)
    }
}

/// A KMPC's roll models (one per roll set).
pub struct RollVersions {
    /// The standard model they are the roll versions of.
    pub(super) base: String,
    /// Its roll model per set, checked against its plant.
    loaded: PerTransfer<KoopmanVersion>,
}

impl RollVersions {
    /// The roll versions of standard model `base`, not loaded yet.
    pub(super) fn new(base: &str) -> Self {
        Self {
            base: base.to_string(),
            loaded: PerTransfer::default(),
        }
    }

    /// The version for `plant`: the shipped roll model of its transfer kind
    /// ([`roll_model_name`]); `None` on the planar plant or when none is shipped; `Err` when the
    /// model does not load or its file was trained on another roll plant than its name says.
    pub(super) fn for_plant(&self, plant: &PlantModel) -> Result<Option<&KoopmanVersion>, String> {
        let PlantModel::Roll(r) = plant else {
            return Ok(None);
        };
        let Some(name) = roll_model_name(&self.base, &r.roll) else {
            return Ok(None);
        };
        let m = ROLL_MODELS
            .iter()
            .find(|m| m.name == name)
            .expect("roll_model_name names a shipped roll model");
        self.loaded
            .get(m.transfer, || Ok(KoopmanVersion::of(load_roll_model(m)?)))
            .map(Some)
    }
}

/// An LHS family: (CR [%], model), ascending in CR.
type Family = Vec<(f64, KoopmanModel)>;

/// The scheduled KMPC's LHS family trained on each roll plant, per transfer kind.
#[derive(Default)]
pub struct RollFamilies {
    loaded: PerTransfer<Family>,
}

impl RollFamilies {
    /// True when every LHS model has a shipped roll version for `roll`'s transfer kind.
    pub fn covers(roll: &RollParams) -> bool {
        LHS_CRS
            .iter()
            .all(|&cr| lhs_name(cr).is_some_and(|base| roll_model_name(base, roll).is_some()))
    }

    /// The family for `plant`: `None` on the planar plant or when a member has no roll version;
    /// `Err` when a model does not load, was trained on another plant, or the bases differ.
    pub(super) fn for_plant(
        &self,
        plant: &PlantModel,
    ) -> Result<Option<&[(f64, KoopmanModel)]>, String> {
        let PlantModel::Roll(r) = plant else {
            return Ok(None);
        };
        if !Self::covers(&r.roll) {
            return Ok(None);
        }
        let transfer = r.roll.transfer_name();
        self.loaded
            .get(transfer, || family_of(transfer))
            .map(|family| Some(family.as_slice()))
    }
}

/// The LHS family's roll models of transfer kind `transfer`, checked to share one basis.
fn family_of(transfer: &str) -> Result<Family, String> {
    let mut family = Vec::with_capacity(LHS_CRS.len());
    for cr in LHS_CRS {
        let base = lhs_name(cr).expect("a shipped CR");
        let m = ROLL_MODELS
            .iter()
            .find(|m| m.base == base && m.transfer == transfer)
            .ok_or_else(|| format!("{base} has no {transfer} roll model"))?;
        family.push((cr, load_roll_model(m)?));
    }
    check_one_basis(&family)
        .map_err(|(cr, reason)| format!("<{transfer} roll family, CR {cr} %>: {reason}"))?;
    Ok(family)
}
