//! The live view's Foxglove services `control/reset` and `control/clear`: the request
//! (protobuf `egomap.v1.ResetRequest` / `egomap.v1.ClearRequest`, may be empty for reset) goes
//! to the server's own queryable over Zenoh and the reply (`egomap.v1.ControlReply`) comes back;
//! an error reply becomes a failed service call with the server's message.

use std::sync::Arc;

use ::foxglove::Schema;
use ::foxglove::websocket::service::{Request, Service, ServiceSchema};

use crate::server::client::Client;
use crate::server::keys::Endpoint;
use crate::server::query::request::Request as ServerRequest;

fn schema(type_name: &str) -> Schema {
    Schema::new(type_name, "protobuf", crate::wire::FILE_DESCRIPTOR_SET)
}

fn service(
    client: &Arc<Client>,
    name_prefix: &str,
    endpoint: Endpoint,
    request_type: &'static str,
) -> Service {
    let service_schema = ServiceSchema::new(request_type)
        .with_request("protobuf", schema(request_type))
        .with_response("protobuf", schema("egomap.v1.ControlReply"));
    let client = client.clone();
    let name = format!("{name_prefix}{}", endpoint.suffix());
    Service::builder(name, service_schema).async_handler_fn(move |call: Request| {
        let client = client.clone();
        async move {
            let payload = call.into_payload().to_vec();
            let request = ServerRequest {
                params: String::new(),
                schema: (!payload.is_empty()).then(|| request_type.to_owned()),
                payload: (!payload.is_empty()).then_some(payload),
            };
            client
                .ask_raw(endpoint, &request)
                .await
                .map_err(|e| e.to_string())
        }
    })
}

/// The services, answered through `client` (a client of one server's key space), named
/// `<name_prefix>control/reset` and `<name_prefix>control/clear` (the live view: no prefix; the
/// monitor: `<robot>/`).
pub(crate) fn services(client: Arc<Client>, name_prefix: &str) -> Vec<Service> {
    vec![
        service(
            &client,
            name_prefix,
            Endpoint::Reset,
            "egomap.v1.ResetRequest",
        ),
        service(
            &client,
            name_prefix,
            Endpoint::Clear,
            "egomap.v1.ClearRequest",
        ),
    ]
}
