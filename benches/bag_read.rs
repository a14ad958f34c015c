//! Reading speed of the rosbag2 reader: payload bytes per second out of the test bags (MCAP
//! with zstd chunks through the index, SQLite3), the ceiling replay's own I/O puts on frames/s.

use std::hint::black_box;
use std::path::{Path, PathBuf};

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use fiber_ends::bag::Bag;

fn testdata(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("testdata/bags")
        .join(name)
}

fn read_all(path: &Path) -> u64 {
    let bag = Bag::open(path).expect("test bag opens");
    let topic = bag.image_topic(None).expect("one image topic").clone();
    bag.messages(&topic)
        .map(|message| message.expect("test bag reads").data.len() as u64)
        .sum()
}

fn bag_read(c: &mut Criterion) {
    let mut group = c.benchmark_group("bag_read");
    for name in ["mono8_mcap", "mono8_db3", "split_mcap"] {
        let path = testdata(name);
        group.throughput(Throughput::Bytes(read_all(&path)));
        group.bench_function(name, |b| b.iter(|| black_box(read_all(&path))));
    }
    group.finish();
}

criterion_group!(benches, bag_read);
criterion_main!(benches);
