//! The openpi wire protocol (BRIEF 3.4, verified against openpi_client 0.1.2): the
//! msgpack-numpy codec, a VLA client with an action-chunk broker, an openpi-compatible policy
//! server, and a proxy that rewrites requests before forwarding them to a real VLA server.
//!
//! On the wire, numpy arrays are **bin-keyed** maps `{b"__ndarray__": true, b"data": bin,
//! b"dtype": str, b"shape": [ints]}` (in that order) and numpy scalars are `{b"__npgeneric__":
//! true, b"data": item, b"dtype": str}`. Decoding rejects malformed input with a typed error;
//! nothing from the wire is trusted (sizes, nesting, data length against shape x itemsize).

mod budget;
mod client;
mod codec;
mod decode;
mod encode;
mod http;
mod proxy;
mod reception;
mod server;

pub use bytes::Bytes;
pub use client::{
    actions, ActionChunkBroker, ClientConfig, PolicyClient, PolicyError, MAX_FRAME_BYTES,
};
pub use codec::{CodecError, CodecLimits, DType, NdArray, Value};
pub use decode::{decode, decode_shared, SHARE_MIN_BYTES};
pub use encode::{encode, encode_into, encoded_len};
pub use proxy::{Passthrough, Proxy, ProxyError, Transform, TransformFactory, READY_CACHE};
pub use server::{
    Handler, HandlerError, Server, ServerConfig, ServerHandle, Service, DEFAULT_MAX_FRAME_BYTES,
};
