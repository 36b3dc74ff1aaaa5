//! What the serve benchmarks share: the request, the CodeGraph serve of its task, and a
//! trivial upstream.

use codegraph_eval::ground_truth_request;
use codegraph_policy::{
    ClientConfig, Handler, NdArray, Proxy, Server, ServerConfig, ServerHandle, Service, Transform,
    Value,
};
use codegraph_serve::ENTRY_KEY;
use codegraph_serve::{CodeGraphServe, PlannerSource, ServeConfig};
use codegraph_sim::{Sim, SimConfig, TaskKind};
use std::sync::Arc;

/// A LIBERO-style request of two 320x240 views with their segmentation (Pick-and-Place
/// Twice, clutter 4).
pub(crate) fn request() -> Value {
    let config = SimConfig {
        clutter: 4,
        ..SimConfig::default()
    };
    let sim = Sim::new(TaskKind::PickPlaceTwice, 0, config).unwrap_or_else(|e| panic!("{e}"));
    ground_truth_request(&sim, TaskKind::PickPlaceTwice.instruction())
}

/// Serve with the task's reference planner, in process.
pub(crate) fn serve() -> CodeGraphServe {
    let planner = TaskKind::PickPlaceTwice.reference_planner();
    CodeGraphServe::new(ServeConfig::new(
        PlannerSource::File(planner.file.into(), planner.source.into()),
        None,
    ))
}

/// An upstream that answers every request with the same `(10, 7)` actions.
pub(crate) struct Fixed;

impl Service for Fixed {
    fn connect(&self) -> (Value, Box<dyn Handler>) {
        (Value::Map(Vec::new()), Box::new(Fixed))
    }
}

impl Handler for Fixed {
    fn infer(&mut self, _request: Value) -> Result<Value, codegraph_policy::HandlerError> {
        Ok(Value::Map(vec![(
            "actions".into(),
            Value::NdArray(NdArray::from_f64(vec![10, 7], &[0.0; 70])),
        )]))
    }
}

/// A server for `service` on a free loopback port, for up to 16 clients.
pub(crate) fn spawn(service: impl Service + 'static) -> ServerHandle {
    let config = ServerConfig {
        max_clients: 16,
        ..ServerConfig::default()
    };
    Server::bind("127.0.0.1:0", Arc::new(service), config)
        .and_then(Server::spawn)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// A trivial upstream and the CodeGraph proxy in front of it: `(upstream, proxy)`.
pub(crate) fn upstream_and_proxy() -> (ServerHandle, ServerHandle) {
    let upstream = spawn(Fixed);
    let serve = serve();
    let proxy = spawn(Proxy::new(
        upstream.url(),
        ClientConfig::default(),
        ENTRY_KEY,
        Box::new(move || Box::new(serve.transform()) as Box<dyn Transform>),
    ));
    (upstream, proxy)
}
