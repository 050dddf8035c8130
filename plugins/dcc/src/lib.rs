//! The DCC policy (thesis ch. 2; Ma et al., "Learning Selective Communication for Multi-Agent
//! Path Finding", DCC): a Q-network whose agents request messages only from the neighbours
//! that change their decision (the decision causal unit, eq. 2.1), request-reply attention
//! communication (eqs. 2.2–2.3) and a dueling head (eq. 2.4); safetensors weights in PyTorch
//! state_dict names; batched CPU inference in the Talk and Decide stages.
//!
//! | module | what |
//! |---|---|
//! | [`architecture`] | layer sizes for any odd field of view, tensor names and shapes |
//! | [`weights`] | loading (with located errors), seeded random initialisation, saving |
//! | [`network`] | the network, its step buffers, the Q head |
//! | [`causal`] | the decision causal unit: counterfactual copies, request pairs (eq. 2.1) |
//! | [`rounds`] | the request and reply attention rounds (eqs. 2.2–2.3) |
//! | [`policy`] | the `Dcc(...)` scene policy (optionally shielded by CS-PIBT: `Dcc(shield: Pibt)`), the plugin, its components and systems |

pub mod architecture;
pub mod causal;
pub mod network;
pub mod policy;
pub mod rounds;
pub mod weights;

pub use architecture::DccArchitecture;
pub use network::{Counterfactuals, DccBuffers, DccNetwork, StepInput};
pub use policy::{
    DccPlugin, DccPolicy, DccRole, DccRuntime, DccSettings, DccSystems, DccWeightsFile,
    HiddenState, ShieldSettings, default_weights_path, load_network, weights_search_path,
};
pub use weights::{DccWeights, WeightsError};
