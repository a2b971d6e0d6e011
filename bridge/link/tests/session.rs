//! Zenoh sessions built from [`ZenohArgs`], the wait helpers, and a decoded round trip.
//! Real peers on loopback, ports 17450-17459.

use std::time::{Duration, Instant};

use footfall_link::*;
use zenoh::bytes::Encoding;

fn args(listen: &[u16], connect: &[u16]) -> ZenohArgs {
    let ep = |p: &u16| format!("tcp/127.0.0.1:{p}");
    ZenohArgs {
        mode: Some(Mode::Peer),
        no_multicast_scouting: true,
        listen: listen.iter().map(ep).collect(),
        connect: connect.iter().map(ep).collect(),
        robot: "talos".into(),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wait_helpers_and_round_trip() {
    let a_args = args(&[17450], &[]);
    let a = a_args.open().await.unwrap();
    let t = Instant::now();
    let err = wait_for_peers(&a, Duration::from_millis(200)).await.unwrap_err();
    assert!(matches!(err, WaitError::NoPeers(_)) && t.elapsed() >= Duration::from_millis(200), "{err}");

    let b = args(&[], &[17450]).open().await.unwrap();
    assert_eq!(wait_for_peers(&b, Duration::from_secs(10)).await.unwrap(), 1);
    assert_eq!(wait_for_peers(&a, Duration::from_secs(10)).await.unwrap(), 1);
    let a_blocking = a.clone();
    let n = tokio::task::spawn_blocking(move || wait_for_peers_blocking(&a_blocking, Duration::from_secs(1)))
        .await
        .unwrap();
    assert_eq!(n.unwrap(), 1);

    let key = a_args.key(Topic::VelocityCommand);
    assert_eq!(key, "footfall/talos/cmd/velocity");
    let publisher = b.declare_publisher(key.clone()).encoding(Encoding::APPLICATION_JSON).await.unwrap();
    let err = wait_for_subscribers(&publisher, Duration::from_millis(200)).await.unwrap_err();
    assert!(matches!(err, WaitError::NoSubscribers { .. }), "{err}");

    let sub = a.declare_subscriber(robot_key_expr("talos")).await.unwrap();
    wait_for_subscribers(&publisher, Duration::from_secs(10)).await.unwrap();
    let cmd = VelocityCommand { header: Header::new(0.5, "base", 1), vx: 0.25, vy: 0.0, wz: -0.1 };
    publisher.put(encode(&cmd).unwrap()).await.unwrap();
    let sample = tokio::time::timeout(Duration::from_secs(10), sub.recv_async()).await.unwrap().unwrap();
    let (robot, topic) = Topic::parse_key(sample.key_expr().as_str()).unwrap();
    assert_eq!((robot, topic), ("talos", Topic::VelocityCommand));
    assert_eq!(sample.encoding(), &Encoding::APPLICATION_JSON);
    assert!(sample.timestamp().is_some(), "ZenohArgs switches timestamping on");
    assert_eq!(decode_any(topic, &sample.payload().to_bytes()).unwrap(), AnyMessage::VelocityCommand(cmd));
    b.close().await.unwrap();
    a.close().await.unwrap();
}
