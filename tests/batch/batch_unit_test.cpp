// `moodflow batch`'s parts on their own: LIST and glob parsing with their error positions, take names, chunks, the
// CSV it writes (read back by libcsv's strict parser through collect_takes), the take locks across processes, the
// states a record resolves to, publishing a take, the summary, and the Slurm script's command line (run by bash).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>

#include "batch_slurm.hpp"
#include "batch_store.hpp"
#include "batch_takes.hpp"

namespace fs = std::filesystem;
using namespace moodflow::app::batch;

namespace {

class Tmp {
 public:
  Tmp() {
    char t[] = "/tmp/moodflow-batch-XXXXXX";
    dir_ = mkdtemp(t);
  }
  ~Tmp() {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path operator/(const std::string& s) const { return dir_ / s; }
  const fs::path& path() const { return dir_; }
  fs::path write(const std::string& name, const std::string& text) const {
    fs::create_directories((dir_ / name).parent_path());
    std::ofstream(dir_ / name, std::ios::binary) << text;
    return dir_ / name;
  }

 private:
  fs::path dir_;
};

std::string read(const fs::path& p) {
  std::ifstream f(p);
  return {std::istreambuf_iterator<char>(f), {}};
}

}  // namespace

TEST(BatchTakes, PlainListSkipsBlankAndCommentLinesAndNamesByStem) {
  Tmp t;
  const auto list = t.write("takes.txt", "# my takes\n\n/data/a/one.mp4\n  /data/b/two.flv  \n#/data/c/not.mp4\n");
  auto takes = collect_takes({list.string()});
  ASSERT_TRUE(takes) << takes.status().message();
  ASSERT_EQ(takes->size(), 2u);
  EXPECT_EQ((*takes)[0].name, "one");
  EXPECT_EQ((*takes)[0].input, "/data/a/one.mp4");
  EXPECT_EQ((*takes)[1].name, "two");
  EXPECT_EQ((*takes)[1].input, "/data/b/two.flv");
  EXPECT_TRUE((*takes)[1].args.empty());
}

TEST(BatchTakes, CsvListColumnsBecomeArgumentsQuotedFieldsIncluded) {
  Tmp t;
  const auto list = t.write("takes.csv",
                            "input,take,speech,expression\n"
                            "/d/x.mp4,first,/d/x.wav,\"happy:0.5, neutral:0.5\"\n"
                            "# a comment row\n"
                            "/d/y.mp4,,\"/d/with \"\"quotes\"\".wav\",\"two\nlines\"\n");
  auto takes = collect_takes({list.string()});
  ASSERT_TRUE(takes) << takes.status().message();
  ASSERT_EQ(takes->size(), 2u);
  EXPECT_EQ((*takes)[0].name, "first");
  ASSERT_EQ((*takes)[0].args.size(), 2u);
  EXPECT_EQ((*takes)[0].args[0], (std::pair<std::string, std::string>{"speech", "/d/x.wav"}));
  EXPECT_EQ((*takes)[0].args[1].second, "happy:0.5, neutral:0.5");
  EXPECT_EQ((*takes)[1].name, "y");  // no take given: the stem
  EXPECT_EQ((*takes)[1].args[0].second, "/d/with \"quotes\".wav");
  EXPECT_EQ((*takes)[1].args[1].second, "two\nlines");
}

TEST(BatchTakes, ATextListWithAnInputHeaderIsACsv) {
  Tmp t;
  const auto list = t.write("takes.txt", "input,speech\n/d/x.mp4,/d/x.wav\n");
  auto takes = collect_takes({list.string()});
  ASSERT_TRUE(takes) << takes.status().message();
  ASSERT_EQ(takes->size(), 1u);
  EXPECT_EQ((*takes)[0].args.at(0).second, "/d/x.wav");
}

TEST(BatchTakes, ListErrorsNameFileAndLine) {
  Tmp t;
  struct Case {
    std::string text, expect;
  } cases[] = {
      {"take,speech\nx,y\n", "takes.csv:1: the header has no column 'input'"},
      {"input,speech\n/a.mp4,/a.wav\n/b.mp4\n", "takes.csv:3: 1 fields for the header's 2"},
      {"input,out\n/a.mp4,/o\n", "takes.csv:1: a column 'out'"},
      {"input,speech\n\n/a.mp4,\"unterminated\n", "takes.csv:3:"},
      {"input,speech\n,/a.wav\n", "takes.csv:2: no input"},
      {"input,input\n/a,/b\n", "takes.csv:1: column 'input' twice"},
  };
  for (const auto& c : cases) {
    const auto list = t.write("takes.csv", c.text);
    auto takes = collect_takes({list.string()});
    ASSERT_FALSE(takes) << c.text;
    EXPECT_NE(takes.status().message().find(c.expect), std::string::npos) << takes.status().message();
  }
  auto missing = collect_takes({(t / "nope.txt").string()});
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.status().message().find("nope.txt: no such list file"), std::string::npos);
}

TEST(BatchTakes, GlobsAreSortedAndAnEmptyGlobIsAnError) {
  Tmp t;
  for (const char* n : {"c.mp4", "a.mp4", "b.mp4", "skip.wav"}) t.write(std::string("clips/") + n, "x");
  fs::create_directories(t / "clips/dir.mp4");  // a folder that matches is not a take
  auto takes = collect_takes({(t / "clips/*.mp4").string()});
  ASSERT_TRUE(takes) << takes.status().message();
  ASSERT_EQ(takes->size(), 3u);
  EXPECT_EQ((*takes)[0].name, "a");
  EXPECT_EQ((*takes)[1].name, "b");
  EXPECT_EQ((*takes)[2].name, "c");
  auto none = collect_takes({(t / "clips/*.mkv").string()});
  ASSERT_FALSE(none);
  EXPECT_NE(none.status().message().find("matches no file"), std::string::npos);
}

TEST(BatchTakes, CollidingStemsTakeTheirFoldersAndTheSameFileTwiceIsAnError) {
  auto names = take_names({"/d/spk1/take1.mp4", "/d/spk2/take1.mp4", "/d/spk2/other.mp4", "/x/a/s.mp4", "/y/a/s.mp4"}, {});
  ASSERT_TRUE(names) << names.status().message();
  EXPECT_EQ(*names, (std::vector<std::string>{"spk1_take1", "spk2_take1", "other", "x_a_s", "y_a_s"}));
  auto same = collect_takes({"/d/a.mp4", "/d/../d/a.mp4"});
  ASSERT_FALSE(same);
  EXPECT_NE(same.status().message().find("listed twice"), std::string::npos) << same.status().message();
  auto clash = take_names({"/d/a.mp4", "/e/b.mp4"}, {"same", "same"});
  ASSERT_FALSE(clash);
  EXPECT_NE(clash.status().message().find("two takes named 'same'"), std::string::npos);
}

TEST(BatchTakes, NamesAreSafeForFolders) {
  EXPECT_EQ(sanitise_name("my take (2).mp4"), "my_take__2__mp4");
  EXPECT_EQ(sanitise_name(".hidden"), "_hidden");
  EXPECT_EQ(sanitise_name("../../etc"), "______etc");
  // None can be one of the batch's own names beside the takes' folders.
  auto names = take_names({"/d/x.failed.mp4", "/d/batch.csv.mp4", "/d/y.partial-h-1.mkv"}, {"", "", ""});
  ASSERT_TRUE(names);
  EXPECT_EQ(*names, (std::vector<std::string>{"x_failed", "batch_csv", "y_partial-h-1"}));
  auto other = take_names({"/d/über take.mp4"}, {});
  ASSERT_TRUE(other);
  for (char c : (*other)[0]) EXPECT_TRUE(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-') << (*other)[0];
}

TEST(BatchTakes, ChunksPartitionTheTakes) {
  std::vector<Take> takes;
  for (int i = 0; i < 23; ++i) takes.push_back({"t" + std::to_string(i), "/x", {}});
  for (int k : {1, 2, 5, 23, 40}) {
    std::multiset<std::string> seen;
    std::size_t biggest = 0, smallest = 1000;
    for (int i = 0; i < k; ++i) {
      auto c = chunk_of(takes, i, k);
      biggest = std::max(biggest, c.size());
      smallest = std::min(smallest, c.size());
      for (const auto& t : c) seen.insert(t.name);
    }
    EXPECT_EQ(seen.size(), takes.size()) << "k=" << k;
    for (const auto& t : takes) EXPECT_EQ(seen.count(t.name), 1u) << "k=" << k;
    EXPECT_LE(biggest - smallest, 1u) << "k=" << k;
  }
  EXPECT_TRUE(parse_chunk("3/10"));
  EXPECT_EQ(*parse_chunk("0/1"), (std::pair<int, int>{0, 1}));
  for (const char* bad : {"10/10", "-1/3", "1", "a/b", "1/0", "1/3x"}) EXPECT_FALSE(parse_chunk(bad)) << bad;
}

TEST(BatchTakes, TheFrozenListReadsBackAsTheSameTakes) {
  Tmp t;
  std::vector<Take> takes = {{"a", "/d/a, with comma.mp4", {{"speech", "/d/\"q\".wav"}, {"expression", "happy"}}},
                             {"b", "/d/b.mp4", {{"speech", ""}, {"expression", "line\nbreak"}}}};
  ASSERT_TRUE(write_takes_csv(takes, (t / "takes.csv").string()).is_ok());
  auto back = collect_takes({(t / "takes.csv").string()});
  ASSERT_TRUE(back) << back.status().message();
  ASSERT_EQ(back->size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ((*back)[i].name, takes[i].name);
    EXPECT_EQ((*back)[i].input, takes[i].input);
    EXPECT_EQ((*back)[i].args, takes[i].args);
  }
  EXPECT_EQ(csv_line({"plain", "a,b", "q\"q", ""}), "plain,\"a,b\",\"q\"\"q\",");
}

TEST(BatchStore, ALockHeldByAnotherProcessIsSeenAndAKilledHolderLeavesTheTakeLost) {
  Tmp t;
  Store s(t / "out");
  ASSERT_TRUE(s.init().is_ok());
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t child = fork();
  if (child == 0) {
    auto lock = s.try_lock("take1");
    Record r;
    r.state = State::kRunning;
    r.pid = getpid();
    r.host = host_name();
    (void)s.write_record("take1", r);
    char c = lock ? 'y' : 'n';
    (void)!write(ready[1], &c, 1);
    pause();
    _exit(0);
  }
  char c = 0;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  ASSERT_EQ(c, 'y');
  EXPECT_TRUE(s.locked("take1"));
  EXPECT_FALSE(s.try_lock("take1"));
  EXPECT_EQ(s.read("take1").state, State::kRunning);
  kill(child, SIGKILL);  // no chance to clean up: the kernel releases the flock
  waitpid(child, nullptr, 0);
  EXPECT_FALSE(s.locked("take1"));
  const Record lost = s.read("take1");
  EXPECT_EQ(lost.state, State::kLost);
  EXPECT_NE(lost.error.find(std::to_string(child)), std::string::npos) << lost.error;
  auto mine = s.try_lock("take1");
  ASSERT_TRUE(mine);
  EXPECT_TRUE(s.locked("take1"));  // this process's own lock counts too
  EXPECT_EQ(s.read("take1").state, State::kRunning);
}

TEST(BatchStore, PublishRenamesThePartialFolderAndTheSummarySaysDone) {
  Tmp t;
  Store s(t / "out");
  ASSERT_TRUE(s.init().is_ok());
  const Take take{"t1", "/d/t1.mp4", {{"speech", "/d/t1.wav"}}};
  const Take other{"t2", "/d/t2.mp4", {{"speech", "/d/t2.wav"}}};
  const Take third{"t3", "/d/t3.mp4", {{"speech", ""}}};
  const fs::path partial = s.partial_dir("t1");
  fs::create_directories(partial);
  std::ofstream(partial / "track.csv") << "frame\n1\n";
  Record done;
  done.state = State::kDone;
  done.exit_code = 0;
  done.frames = 42;
  done.seconds = 1.5;
  // A folder of the take's name that is not a batch's output is left alone: an error.
  fs::create_directories(s.take_dir("t1"));
  std::ofstream(s.take_dir("t1") / "stale.txt") << "old";
  const moodflow::Status foreign = s.publish(take, partial, done, "g.toml");
  ASSERT_FALSE(foreign.is_ok());
  EXPECT_NE(foreign.message().find("not a batch's output"), std::string::npos) << foreign.message();
  EXPECT_TRUE(fs::exists(s.take_dir("t1") / "stale.txt"));
  // An earlier output of the batch (its manifest) is replaced.
  std::ofstream(s.take_dir("t1") / ".moodflow-take.json") << "{\"status\": \"done\"}\n";
  ASSERT_TRUE(s.publish(take, partial, done, "g.toml").is_ok());
  EXPECT_FALSE(fs::exists(partial));
  EXPECT_TRUE(fs::exists(s.take_dir("t1") / "track.csv"));
  EXPECT_FALSE(fs::exists(s.take_dir("t1") / "stale.txt"));
  Record failed;
  failed.state = State::kFailed;
  failed.exit_code = 1;
  failed.frames = 0;
  failed.error = "node 'video' (video_file): open failed: t2.mp4, \"corrupt\"";
  ASSERT_TRUE(s.write_record("t2", failed).is_ok());
  auto recs = s.write_summary({take, other, third});
  ASSERT_TRUE(recs) << recs.status().message();
  EXPECT_EQ((*recs)[0].state, State::kDone);
  EXPECT_EQ((*recs)[0].frames, 42);
  EXPECT_EQ((*recs)[1].state, State::kFailed);
  EXPECT_EQ((*recs)[2].state, State::kPending);
  EXPECT_EQ(read(s.summary_path()),
            "take,input,status,exit_code,frames,seconds,error\n"
            "t1,/d/t1.mp4,done,0,42,1.50,\n"
            "t2,/d/t2.mp4,failed,1,0,0.00,\"node 'video' (video_file): open failed: t2.mp4, \"\"corrupt\"\"\"\n"
            "t3,/d/t3.mp4,pending,,,,\n");
  // Leftovers of earlier runs go when the take starts again: the partial folder its record names, its failed folder,
  // a publish's .old- folder; nothing of another take's, nothing outside DIR.
  Record lost;
  lost.state = State::kRunning;
  lost.partial = (s.out() / "t2.partial-otherhost-99").string();
  ASSERT_TRUE(s.write_record("t2", lost).is_ok());
  fs::create_directories(s.out() / "t2.partial-otherhost-99");
  fs::create_directories(s.failed_dir("t2"));
  fs::create_directories(s.out() / "t2.old-otherhost-99");  // DIR/t2 is not there: it goes back
  fs::create_directories(s.out() / "t20.partial-h-1");     // another take's
  s.clear_leftovers("t2");
  EXPECT_FALSE(fs::exists(s.out() / "t2.partial-otherhost-99"));
  EXPECT_FALSE(fs::exists(s.failed_dir("t2")));
  EXPECT_FALSE(fs::exists(s.out() / "t2.old-otherhost-99"));
  EXPECT_TRUE(fs::exists(s.take_dir("t2")));
  EXPECT_TRUE(fs::exists(s.out() / "t20.partial-h-1"));
  Record elsewhere;
  elsewhere.state = State::kRunning;
  elsewhere.partial = (t.path() / "outside").string();
  fs::create_directories(t.path() / "outside");
  ASSERT_TRUE(s.write_record("t3", elsewhere).is_ok());
  s.clear_leftovers("t3");
  EXPECT_TRUE(fs::exists(t.path() / "outside"));
}

TEST(BatchSlurm, TheArrayScriptRunsOneChunkPerTaskWithTheWordsIntact) {
  Tmp t;
  moodflow::app::BatchArgs a;
  a.graph = "/g/batch track.toml";
  a.out = "/o/it's here";
  a.jobs = 2;
  a.retry = true;
  a.opts.args = {"performer=/p/perf dir", "expression=happy:0.5, neutral:0.5"};
  SlurmOptions o;
  o.partition = "gpu";
  o.max_parallel = 4;
  o.cpus_per_task = 3;
  const std::string script = slurm_array_script(a, o, "/bin/echo", "/work", "/o/takes.csv", "/o/logs", 7);
  EXPECT_NE(script.find("#SBATCH --array=0-6%4\n"), std::string::npos) << script;
  EXPECT_NE(script.find("#SBATCH --partition=gpu\n"), std::string::npos);
  EXPECT_NE(script.find("#SBATCH --cpus-per-task=3\n"), std::string::npos);
  EXPECT_NE(script.find("#SBATCH --output=/o/logs/task-%a.log\n"), std::string::npos);
  // Run by bash as Slurm would, with /bin/echo standing in for moodflow: the arguments come out word for word.
  const fs::path sh = t.write("array.sbatch", script);
  const std::string cmd = "SLURM_ARRAY_TASK_ID=5 bash " + sh.string() + " > " + (t / "out.txt").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  EXPECT_EQ(read(t / "out.txt"),
            "batch /g/batch track.toml --inputs /o/takes.csv --out /o/it's here --jobs 2 --retry --arg performer=/p/perf dir "
            "--arg expression=happy:0.5, neutral:0.5 --chunk 5/7\n");
  EXPECT_EQ(shell_quote("it's"), "'it'\\''s'");
  EXPECT_EQ(shell_quote("plain/path.toml"), "plain/path.toml");
  EXPECT_EQ(shell_quote(""), "''");
}
