//! Route queries over the in-memory graph (`/v1/maps/{id}/routes`).

use super::Api;

pub(super) fn routes(api: Api) -> Api {
    api
}
