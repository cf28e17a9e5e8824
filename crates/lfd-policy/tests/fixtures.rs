//! The committed fixture bundle is fresh (regenerating it gives the same
//! bytes) and loads for its task.

#[path = "support/fixture.rs"]
mod fixture;

use std::path::PathBuf;

use lfd_policy::{BundleCheck, PolicyBundle};
use lfd_task::Positioning;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn committed_fixture_bundle_is_fresh_and_loads() {
    let (bytes, expect) = fixture::positioning_small();
    let committed = std::fs::read(root().join(fixture::BUNDLE_PATH))
        .expect("fixture exists: run `cargo run -p lfd-policy --example gen_fixtures`");
    assert!(
        committed == bytes,
        "{} is stale: run `cargo run -p lfd-policy --example gen_fixtures`",
        fixture::BUNDLE_PATH
    );
    let committed_expect =
        std::fs::read_to_string(root().join(fixture::EXPECT_PATH)).expect("expectation exists");
    assert_eq!(
        committed_expect,
        expect,
        "{} is stale",
        fixture::EXPECT_PATH
    );
    let task = Positioning::new();
    let bundle = PolicyBundle::from_bytes(
        &committed,
        &BundleCheck {
            task: &task,
            robot_profile: Some("rmp200"),
        },
    )
    .expect("loads");
    assert_eq!(bundle.policy.sub_policies()[0].dataset().len(), 300);
}
