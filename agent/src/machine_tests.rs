//! The agent's state machine on a fake clock: every test steps
//! [`Agent::step`] with made-up times and reads the messages it would send.
//! Nothing sleeps and no bus is involved.

use std::time::{Duration, Instant};

use p2x_core::{CellPos, Grid};
use p2x_protocol::msg::*;

use super::*;
use crate::runner::AgentConfig;

/// Two corridors joined at the right: from the top-left the lower one is
/// partly hidden.
pub(super) fn world() -> Grid {
    Grid::from_ascii(
        "##############
         #............#
         #............#
         ##########...#
         #............#
         #............#
         ##############",
        0.2,
    )
    .unwrap()
}

struct Clocked<'a> {
    agent: Agent<'a>,
    t0: Instant,
    now: Instant,
}

impl<'a> Clocked<'a> {
    fn new(truth: &'a Grid, config: AgentConfig) -> Self {
        let t0 = Instant::now();
        Self { agent: Agent::simulated(&config, truth, CellPos::new(1, 1), t0).unwrap(), t0, now: t0 }
    }
    fn at(&mut self, s: f64) -> &mut Self {
        self.now = self.t0 + Duration::from_secs_f64(s);
        self
    }
    fn step(&mut self, e: AgentEvent) -> Result<Vec<Message>, AgentError> {
        Ok(self.agent.step(e, self.now)?.send.into_iter().map(|e| e.message).collect())
    }
    fn tick(&mut self) -> Vec<Message> {
        self.step(AgentEvent::Tick).unwrap()
    }
    fn down(&mut self, m: Message) -> Result<Vec<Message>, AgentError> {
        self.step(AgentEvent::Downlink(Envelope::new(1, m)))
    }
    fn welcome(&mut self) {
        self.down(Message::Welcome(Welcome { coordinator: 7 })).unwrap();
    }
}

fn hellos(sent: &[Message]) -> usize {
    sent.iter().filter(|m| matches!(m, Message::Hello(_))).count()
}

fn tile_seqs(sent: &[Message]) -> Vec<u64> {
    sent.iter().filter_map(|m| if let Message::MapTile(t) = m { Some(t.seq) } else { None }).collect()
}

fn poses(sent: &[Message]) -> Vec<&Pose> {
    sent.iter().filter_map(|m| if let Message::Pose(p) = m { Some(p) } else { None }).collect()
}

#[test]
fn hello_repeats_until_a_welcome_then_tiles_and_the_pose_flow() {
    let truth = world();
    let mut k = Clocked::new(&truth, AgentConfig::default());
    assert_eq!(hellos(&k.tick()), 1);
    assert_eq!(hellos(&k.at(0.1).tick()), 0, "hello every 0.25 s, not every tick");
    let again = k.at(0.3).tick();
    assert_eq!(hellos(&again), 1);
    assert!(tile_seqs(&again).is_empty(), "no tiles before a coordinator has registered the robot");
    k.welcome();
    let sent = k.at(0.5).tick();
    assert_eq!(hellos(&sent), 0);
    let seqs = tile_seqs(&sent);
    assert_eq!(seqs, (1..=seqs.len() as u64).collect::<Vec<_>>(), "tiles numbered in order from 1");
    let pose = poses(&sent)[0];
    assert_eq!((pose.map_seq, pose.at, pose.mode), (seqs.len() as u64, WireCell { row: 1, col: 1 }, RobotMode::Idle));
    // the coordinator lost them: only what it may not have is sent again
    k.down(Message::ResyncSince(0)).unwrap();
    let again = tile_seqs(&k.at(0.7).tick());
    assert_eq!(again.len(), seqs.len());
    assert!(again[0] > *seqs.last().unwrap(), "new sequence numbers");
}

#[test]
fn a_goal_is_walked_and_its_feedback_names_the_last_tile_sent() {
    let truth = world();
    let mut k = Clocked::new(&truth, AgentConfig::default());
    k.welcome();
    k.at(0.1).tick();
    // a frontier cell of the robot's own map it can reach (A* on its map: no route given)
    let map = &k.agent.map;
    let target = (0..map.height())
        .flat_map(|r| (0..map.width()).map(move |c| CellPos::new(r, c)))
        .filter(|&c| p2x_core::frontier::is_frontier_with(map, c, false))
        .filter(|&c| p2x_core::nav::astar(map, CellPos::new(1, 1), c).is_some())
        .max_by_key(|c| c.row * 100 + c.col)
        .expect("the lower corridor is partly hidden: a frontier");
    let goal = Goal {
        plan_id: 5,
        target: Some(WireCell { row: target.row, col: target.col }),
        room: None,
        alternatives: vec![],
        route: vec![],
        expiry_ms: 0,
        plan: None,
    };
    assert!(k.down(Message::Goal(goal)).unwrap().is_empty(), "reachable: no feedback yet");
    assert!(k.agent.is_following());
    let mut last_tile = 0;
    for n in 0..40 {
        let sent = k.at(0.2 + 0.01 * f64::from(n)).tick();
        last_tile = tile_seqs(&sent).last().copied().unwrap_or(last_tile);
        if let Some(Message::Feedback(f)) = sent.iter().find(|m| matches!(m, Message::Feedback(_))) {
            assert_eq!(f.plan_id, 5);
            assert!(matches!(f.status, GoalStatus::Reached | GoalStatus::Cleared), "{:?}", f.status);
            assert_eq!(f.map_seq, last_tile, "the feedback names the last tile sent before it");
            assert!(!k.agent.is_following());
            assert!(k.agent.path.len() > 2, "it walked: {:?}", k.agent.path);
            return;
        }
    }
    panic!("no feedback after 40 moves");
}

#[test]
fn a_silent_coordinator_leaves_the_robot_alone_and_a_welcome_takes_it_back() {
    let truth = world();
    let mut k = Clocked::new(&truth, AgentConfig::default());
    k.welcome();
    // a short goal in sight: cleared at the first move
    let goal = Goal {
        plan_id: 1,
        target: Some(WireCell { row: 2, col: 3 }),
        room: None,
        alternatives: vec![],
        route: vec![],
        expiry_ms: 0,
        plan: None,
    };
    k.at(0.1).down(Message::Goal(goal)).unwrap();
    assert!(k.at(0.2).tick().iter().any(|m| matches!(m, Message::Feedback(_))));
    k.at(3.0).tick();
    assert!(!k.agent.is_following(), "waiting for the coordinator's next goal");
    k.at(3.2).tick(); // 3 s of silence
    assert!(k.agent.is_following(), "exploring alone: the lower corridor is not all seen");
    let sent = k.at(3.3).tick();
    assert_eq!(hellos(&sent), 1, "and saying hello again");
    k.at(3.4).welcome();
    assert!(!k.agent.is_following(), "the coordinator's again: the solo goal is dropped");
}

#[test]
fn refusals_versions_and_silence_end_an_unregistered_agent_only() {
    let truth = world();
    let refused = Message::Refused(Refused { reason: "frame".into() });
    let mut k = Clocked::new(&truth, AgentConfig::default());
    assert!(matches!(k.down(refused.clone()), Err(AgentError::Refused { id: 1, .. })));
    let mut k = Clocked::new(&truth, AgentConfig::default());
    assert!(matches!(k.step(AgentEvent::VersionMismatch(99)), Err(AgentError::Version(99, _))));
    // registered: a refusal or another version on its key is a peer's, not the coordinator's
    let mut k = Clocked::new(&truth, AgentConfig::default());
    k.welcome();
    assert!(k.down(refused).is_ok());
    assert!(k.step(AgentEvent::VersionMismatch(99)).is_ok());
    // nobody ever answers: it gives up after give_up_after_s
    let mut k = Clocked::new(&truth, AgentConfig { give_up_after_s: 30.0, ..AgentConfig::default() });
    k.at(29.0).tick();
    assert!(matches!(k.at(30.5).step(AgentEvent::Tick), Err(AgentError::NoCoordinator(1))));
}

#[test]
fn the_end_is_a_final_pose_and_a_bye_after_every_tile() {
    let truth = world();
    let mut k = Clocked::new(&truth, AgentConfig::default());
    k.welcome();
    k.down(Message::Goal(Goal::end())).unwrap();
    assert!(k.agent.is_done());
    let (last, report) = k.agent.finish();
    let last: Vec<Message> = last.into_iter().map(|e| e.message).collect();
    let n = last.len();
    assert!(
        matches!(&last[n - 2], Message::Pose(p) if p.mode == RobotMode::Finished && p.map_seq == report.tiles_sent)
    );
    assert!(matches!(last[n - 1], Message::Bye));
    assert_eq!(tile_seqs(&last).len() as u64, report.tiles_sent, "tiles never published go out at the end");
    assert!(report.finished);
}

#[test]
fn routes_from_the_wire_are_followed_only_inside_the_map_one_step_at_a_time() {
    let map = Grid::from_ascii("#####\n#...#\n#####", 0.2).unwrap();
    let c = CellPos::new;
    assert!(is_path_in(&map, &[c(1, 1), c(1, 2), c(1, 3)]));
    assert!(!is_path_in(&map, &[c(1, 1), c(1, 3)]), "a jump");
    assert!(!is_path_in(&map, &[c(1, 1), c(u32::MAX, u32::MAX)]), "outside the map");
}

/// The messages of an agent ticked at every millisecond (the old busy
/// loop) or only when [`Agent::next_due`] says, with a goal at 50 ms, and
/// the ticks it took, and when it stopped. Silence after the welcome
/// leaves it alone, and it gives up with nothing left to explore.
fn drive(truth: &Grid, only_when_due: bool) -> (Vec<(u64, Message)>, usize, u64) {
    let config = AgentConfig { step_hz: 5.0, ..AgentConfig::default() };
    let mut k = Clocked::new(truth, config);
    let ms = |k: &Clocked, t: Instant| (t - k.t0).as_millis() as u64;
    let goal = Goal {
        plan_id: 3,
        target: Some(WireCell { row: 5, col: 2 }),
        room: None,
        alternatives: vec![],
        // along the upper corridor, down at the right, back along the lower
        route: (1..=11)
            .map(|col| (1, col))
            .chain((2..=4).map(|row| (row, 11)))
            .chain((2..=10).rev().map(|col| (4, col)))
            .chain([(5, 2)])
            .map(|(row, col)| WireCell { row, col })
            .collect(),
        expiry_ms: 0,
        plan: None,
    };
    let (mut sent, mut ticks, mut end) = (Vec::new(), 0, 0);
    let mut events = vec![(0, Message::Welcome(Welcome { coordinator: 7 })), (50, Message::Goal(goal))];
    events.reverse();
    let mut t = 0;
    while t <= 6000 && !k.agent.is_done() {
        k.now = k.t0 + Duration::from_millis(t);
        while events.last().is_some_and(|(at, _)| *at == t) {
            let (_, m) = events.pop().unwrap();
            sent.extend(k.down(m).unwrap().into_iter().map(|m| (t, m)));
        }
        sent.extend(k.tick().into_iter().map(|m| (t, m)));
        (ticks, end) = (ticks + 1, t);
        t = match only_when_due {
            false => t + 1,
            true => {
                let due = ms(&k, k.agent.next_due(k.now)).max(t + 1);
                events.last().map_or(due, |(at, _)| due.min(*at))
            }
        };
    }
    (sent, ticks, end)
}

#[test]
fn ticks_only_when_due_send_what_a_busy_loop_sends() {
    let truth = world();
    let (busy, busy_ticks, busy_end) = drive(&truth, false);
    let (due, due_ticks, due_end) = drive(&truth, true);
    let ended = busy.iter().find_map(|(t, m)| match m {
        Message::Feedback(f) if f.plan_id == 3 => Some((*t, f.status)),
        _ => None,
    });
    assert!(matches!(ended, Some((t, GoalStatus::Reached | GoalStatus::Cleared)) if t > 1000), "walked: {ended:?}");
    assert!(busy_end > 3000 && busy_end < 3200, "3 s of silence, then alone with nothing left: {busy_end} ms");
    assert_eq!(due_end, busy_end);
    assert!(busy.len() > 20, "{} messages", busy.len());
    assert_eq!(due, busy, "the same messages at the same times");
    assert!(due_ticks * 10 < busy_ticks, "{due_ticks} ticks when due against {busy_ticks}");
}
