// Linked with one model library whole (tests/standalone/CMakeLists.txt): the link is the check.
int main() { return 0; }
