# A project outside grpo that uses only the installed package.
cmake_minimum_required(VERSION 3.18)
project(grpo_consumer LANGUAGES CXX)
find_package(grpo 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE grpo::grpo)
